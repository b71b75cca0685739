//! Fuzzing-sized proptest runs of the constructors: long random inputs with NaN, inf, subnormals
//! and huge values; an oracle written from the documented rules decides Ok or which error.

use proptest::prelude::*;
use std::time::Instant;

use tg1d_core::adjoint::misfit;
use tg1d_core::forward::simulate;
use tg1d_core::model::{Condition, Problem, Series, Vessel, Windkessel};
use tg1d_core::observe::Observations;
use tg1d_core::optim::{Bounds, EstimateOptions, GlobalSearch, Regularization};
use tg1d_core::params::{Param, PARAM_NAMES};
use tg1d_core::{Mesh, Tg1dError};
use tg1d_tests::hardening::*;

fn wild_len(max: usize) -> BoxedStrategy<usize> {
    if max > 64 {
        prop_oneof![6 => 0usize..8, 3 => 8usize..64, 1 => 64usize..max].boxed()
    } else {
        prop_oneof![6 => 0usize..8.min(max), 3 => 0usize..max].boxed()
    }
}

fn wild_vec(max: usize) -> impl Strategy<Value = Vec<f64>> {
    wild_len(max).prop_flat_map(|n| prop::collection::vec(wild_f64(), n))
}

/// A sequence shaped to reach every branch: raw, sorted, sorted with one wild value injected, or
/// built increasing from random gaps (which may underflow into duplicates or overflow to inf).
fn sequence(max: usize) -> impl Strategy<Value = Vec<f64>> {
    (
        wild_vec(max),
        0u8..5,
        wild_f64(),
        any::<usize>(),
        wild_f64(),
        wild_len(max),
        -320.0..308.0f64,
    )
        .prop_map(|(mut v, mode, inj, pos, start, n, gexp)| {
            match mode {
                0 => {}
                1 | 2 => {
                    v.sort_by(|a, b| a.total_cmp(b));
                    v.dedup();
                    if mode == 2 && !v.is_empty() {
                        let k = pos % v.len();
                        v[k] = inj;
                    }
                }
                4 => {
                    // only huge magnitudes, sorted: neighbours far apart (z[i+1] - z[i] may overflow)
                    v.retain(|x| x.abs() >= 1e300);
                    v.sort_by(|a, b| a.total_cmp(b));
                    v.dedup();
                    if v.len() < 3 {
                        v = vec![-1e308, 1e308, f64::MAX];
                    }
                }
                _ => {
                    let gap = 10f64.powf(gexp);
                    let mut z = if start.is_finite() { start } else { 0.0 };
                    v = (0..n)
                        .map(|i| {
                            let r = z;
                            z += gap * (1.0 + (i % 3) as f64);
                            r
                        })
                        .collect();
                }
            }
            v
        })
}

fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

fn first_not_increasing(v: &[f64]) -> Option<usize> {
    (1..v.len()).find(|&i| !(v[i] > v[i - 1]))
}

/// The message of `e` has the name and every key.
fn names_it(e: &Tg1dError, name: &str, keys: &[String]) -> bool {
    input_name(e) == Some(name) && keys.iter().all(|k| e.to_string().contains(k.as_str()))
}

fn fuzz<S: Strategy>(
    title: &str,
    base_cases: u32,
    salt: u64,
    strategy: S,
    check: impl Fn(S::Value, &mut Tally),
) -> Tally
where
    S::Value: std::fmt::Debug,
{
    let t0 = Instant::now();
    let mut r = runner(n_cases(base_cases), salt);
    let t = campaign(&mut r, &strategy, |v, t| {
        t.cases += 1;
        check(v, t);
    });
    t.report(title, t0.elapsed().as_secs_f64());
    t
}

#[test]
fn fuzz_mesh_from_nodes() {
    let t = fuzz(
        "fuzz Mesh::from_nodes",
        40_000,
        10,
        sequence(1000),
        |z, t| {
            let r = catch(|| Mesh::from_nodes(z.clone()));
            t.result("Mesh::from_nodes", &r);
            let expected = if z.len() < 3 {
                Some(format!("got {}", z.len()))
            } else if let Some(i) = first_non_finite(&z) {
                Some(format!("node {i}"))
            } else {
                first_not_increasing(&z).map(|i| format!("z[{}]", i - 1))
            };
            match (&r, &expected) {
                (Err(p), _) => t.violation("Mesh::from_nodes panics", || {
                    format!("{p}: {}", dbg_short(&z))
                }),
                (Ok(Ok(m)), None) => {
                    if m.z().len() != z.len()
                        || m.z()
                            .iter()
                            .zip(&z)
                            .any(|(a, b)| a.to_bits() != b.to_bits())
                    {
                        t.violation("Mesh::from_nodes: nodes not kept as given", || {
                            dbg_short(&z)
                        });
                    }
                    if m.h().iter().any(|h| !h.is_finite() || !(*h > 0.0)) {
                        t.violation("Mesh::from_nodes accepts nodes whose element size z[i+1] - z[i] overflows to inf", || dbg_short(&z));
                    }
                    if m.h().iter().any(|h| !(1.0 / h).is_finite()) {
                        t.note("accepted: an element so small that 1/h overflows (subnormal h)");
                    }
                    if catch(|| (m.locate(z[z.len() / 2]), m.derivative(&vec![1.0; z.len()])))
                        .is_err()
                    {
                        t.violation(
                            "Mesh::locate / derivative panics on an accepted mesh",
                            || dbg_short(&z),
                        );
                    }
                }
                (Ok(Ok(_)), Some(k)) => t
                    .violation("Mesh::from_nodes accepts invalid nodes", || {
                        format!("expected {k}: {}", dbg_short(&z))
                    }),
                (Ok(Err(e)), None) => {
                    // nodes whose spacing overflows may be refused (naming `nodes`)
                    let overflow = z.windows(2).any(|w| !(w[1] - w[0]).is_finite());
                    if !(overflow && input_name(e) == Some("nodes")) {
                        t.violation("Mesh::from_nodes refuses valid nodes", || {
                            format!("{e}: {}", dbg_short(&z))
                        });
                    }
                }
                (Ok(Err(e)), Some(k)) => {
                    if !names_it(e, "nodes", &[k.clone()]) {
                        t.violation(
                            "Mesh::from_nodes: the error does not name `nodes` and the index",
                            || format!("expected {k}, got {e}"),
                        );
                    }
                }
            }
        },
    );
    t.assert_clean();
}

#[test]
fn fuzz_mesh_uniform() {
    let n_el = prop_oneof![10 => 0usize..6, 10 => 6usize..3000, 1 => Just(usize::MAX), 1 => Just(usize::MAX / 4)];
    let t = fuzz(
        "fuzz Mesh::uniform",
        30_000,
        11,
        (
            wild_f64(),
            prop_oneof![1 => wild_f64(), 1 => log_uniform(1e-12, 1e3)],
            n_el,
        ),
        |(start, length, n), t| {
            let r = catch(|| Mesh::uniform(start, length, n));
            t.result("Mesh::uniform", &r);
            let ex = || format!("start {start:e}, length {length:e}, n_elements {n}");
            let expected = if !(length > 0.0) || !length.is_finite() {
                Some("length")
            } else if !start.is_finite() {
                Some("start")
            } else if n < 2 {
                Some("n_elements")
            } else {
                None
            };
            match (&r, expected) {
                (Err(p), _) => t.violation("Mesh::uniform panics", || format!("{p}: {}", ex())),
                (Ok(Ok(m)), None) => {
                    if m.n_elements() != n || m.h().iter().any(|h| !h.is_finite() || !(*h > 0.0)) {
                        t.violation(
                            "Mesh::uniform: a mesh with wrong size or non-finite elements",
                            || ex(),
                        );
                    }
                }
                (Ok(Ok(_)), Some(k)) => t.violation("Mesh::uniform accepts invalid input", || {
                    format!("expected {k}: {}", ex())
                }),
                (Ok(Err(e)), Some(k)) => {
                    if input_name(e) != Some(k) {
                        t.violation("Mesh::uniform: the error names another argument", || {
                            format!("expected {k}, got {e}")
                        });
                    }
                }
                (Ok(Err(e)), None) => {
                    // start, length and n_elements are all valid, yet the nodes start + i h may not be
                    // finite or increasing (start + length overflows, or h is below the spacing of
                    // floats at start), or too many to allocate: a refusal must then name one of the
                    // arguments, not `nodes`, which the caller never gave
                    let h = length / n as f64;
                    let representable = n <= 10_000_000
                        && (0..=n).all(|i| (start + h * i as f64).is_finite())
                        && (1..=n).all(|i| start + h * i as f64 > start + h * (i - 1) as f64);
                    if input_name(e) == Some("nodes") {
                        t.violation("Mesh::uniform: the error names `nodes` (and 'sort them'), which the caller did not give", || {
                        format!("{}: {e}", ex())
                    });
                    } else if representable
                        || !matches!(input_name(e), Some("start" | "length" | "n_elements"))
                    {
                        t.violation("Mesh::uniform refuses valid input", || {
                            format!("{}: {e}", ex())
                        });
                    }
                }
            }
        },
    );
    t.assert_clean();
}

/// A field: n values (mostly), positive normal values with wild ones injected.
fn field_values(
    lo: f64,
    hi: f64,
) -> impl Strategy<Value = (Option<usize>, Vec<f64>, Vec<(usize, f64)>)> {
    (
        prop_oneof![8 => Just(None), 1 => (0usize..600).prop_map(Some)],
        prop::collection::vec(log_uniform(lo, hi), 37),
        prop_oneof![3 => Just(Vec::new()), 1 => prop::collection::vec((any::<usize>(), wild_f64()), 1..3)],
    )
}

fn make_field(n: usize, f: &(Option<usize>, Vec<f64>, Vec<(usize, f64)>)) -> Vec<f64> {
    let len = f.0.unwrap_or(n);
    let mut v: Vec<f64> = f.1.iter().cycle().take(len).cloned().collect();
    if !v.is_empty() {
        for (i, x) in &f.2 {
            let k = i % v.len();
            v[k] = *x;
        }
    }
    v
}

fn field_error(name: &str, f: &[f64], n: usize) -> Option<(String, String)> {
    if f.len() != n {
        return Some((name.into(), format!("has {} values", f.len())));
    }
    f.iter()
        .position(|v| !(*v > 0.0) || !v.is_finite())
        .map(|i| (name.into(), format!("node {i}")))
}

fn positive_error(name: &str, v: f64) -> Option<(String, String)> {
    (!(v > 0.0) || !v.is_finite()).then(|| (name.into(), "must be a finite number > 0".into()))
}

#[test]
fn fuzz_vessel_new() {
    let strat = (
        (2usize..600, field_values(1e-3, 1e3), field_values(1e2, 1e7)),
        (
            scalar(0.1, 2.0),
            scalar(1.0, 1.3),
            prop_oneof![8 => 0.0..100.0f64, 2 => wild_f64()],
            scalar(0.5, 2.0),
            prop_oneof![8 => -1e4..1e4f64, 2 => wild_f64()],
        ),
    );
    let t = fuzz(
        "fuzz Vessel::builder().beta0()",
        30_000,
        12,
        strat,
        |((n_el, fa, fb), (beta1, alpha, kr, rho, pext)), t| {
            let mesh = Mesh::uniform(0.0, 1.0, n_el).unwrap();
            let n = n_el + 1;
            let (a0, b0) = (make_field(n, &fa), make_field(n, &fb));
            let r = catch(|| {
                Vessel::builder(mesh.clone(), a0.clone())
                    .beta0(b0.clone())
                    .beta1(beta1)
                    .alpha(alpha)
                    .friction(kr)
                    .density(rho)
                    .external_pressure(pext)
                    .build()
            });
            t.result("Vessel::builder().beta0()", &r);
            let expected = field_error("area0", &a0, n)
                .or_else(|| field_error("beta0", &b0, n))
                .or_else(|| positive_error("beta1", beta1))
                .or_else(|| positive_error("alpha", alpha))
                .or_else(|| positive_error("density", rho))
                .or_else(|| {
                    (!(kr >= 0.0) || !kr.is_finite())
                        .then(|| ("friction".into(), "must be finite and >= 0".into()))
                })
                .or_else(|| {
                    (!pext.is_finite())
                        .then(|| ("external_pressure".into(), "must be finite".into()))
                });
            let ex = || {
                format!("n {n}, a0 {}, beta0 {}, beta1 {beta1}, alpha {alpha}, kr {kr}, rho {rho}, pext {pext}", dbg_short(&a0), dbg_short(&b0))
            };
            match (&r, &expected) {
                (Err(p), _) => t.violation("Vessel::builder().beta0() panics", || {
                    format!("{p}: {}", ex())
                }),
                (Ok(Ok(v)), None) => {
                    if v.a0() != a0
                        || v.beta0() != b0
                        || v.beta().is_some()
                        || v.beta1().to_bits() != beta1.to_bits()
                    {
                        t.violation("Vessel::builder().beta0(): fields not kept as given", ex);
                    }
                }
                (Ok(Ok(_)), Some((k, _))) => t
                    .violation("Vessel::builder().beta0() accepts invalid input", || {
                        format!("expected {k}: {}", ex())
                    }),
                (Ok(Err(e)), None) => t
                    .violation("Vessel::builder().beta0() refuses valid input", || {
                        format!("{e}: {}", ex())
                    }),
                (Ok(Err(e)), Some((k, key))) => {
                    if !names_it(e, k, &[key.clone()]) {
                        t.violation(
                            "Vessel::builder().beta0(): the error does not name the first invalid argument",
                            || format!("expected {k} ({key}), got {e}"),
                        );
                    }
                }
            }
        },
    );
    t.assert_clean();
}

#[test]
fn fuzz_vessel_with_beta() {
    let strat = (
        (2usize..600, field_values(1e-3, 1e3)),
        (
            prop_oneof![6 => log_uniform(1e3, 1e7), 1 => log_uniform(1e-310, 1e-300), 1 => log_uniform(1e300, 1e308), 2 => wild_f64()],
            scalar(1.0, 1.3),
            prop_oneof![8 => 0.0..100.0f64, 2 => wild_f64()],
            scalar(0.5, 2.0),
            prop_oneof![8 => -1e4..1e4f64, 2 => wild_f64()],
        ),
    );
    let t = fuzz(
        "fuzz Vessel::builder().beta()",
        30_000,
        13,
        strat,
        |((n_el, fa), (beta, alpha, kr, rho, pext)), t| {
            let mesh = Mesh::uniform(0.0, 1.0, n_el).unwrap();
            let n = n_el + 1;
            let a0 = make_field(n, &fa);
            let r = catch(|| {
                Vessel::builder(mesh.clone(), a0.clone())
                    .beta(beta)
                    .alpha(alpha)
                    .friction(kr)
                    .density(rho)
                    .external_pressure(pext)
                    .build()
            });
            t.result("Vessel::builder().beta()", &r);
            let derived: Vec<f64> = a0.iter().map(|a| 2.0 * rho * a * beta).collect();
            let expected = positive_error("beta", beta)
                .or_else(|| positive_error("density", rho))
                .or_else(|| field_error("area0", &a0, n))
                .or_else(|| field_error("beta0 = 2 rho A0 beta", &derived, n))
                .or_else(|| positive_error("alpha", alpha))
                .or_else(|| {
                    (!(kr >= 0.0) || !kr.is_finite())
                        .then(|| ("friction".into(), "must be finite and >= 0".into()))
                })
                .or_else(|| {
                    (!pext.is_finite())
                        .then(|| ("external_pressure".into(), "must be finite".into()))
                });
            let ex = || {
                format!(
                    "n {n}, a0 {}, beta {beta:e}, alpha {alpha}, kr {kr}, rho {rho}, pext {pext}",
                    dbg_short(&a0)
                )
            };
            match (&r, &expected) {
                (Err(p), _) => t.violation("Vessel::builder().beta() panics", || {
                    format!("{p}: {}", ex())
                }),
                (Ok(Ok(v)), None) => {
                    if v.a0() != a0
                        || v.beta() != Some(beta)
                        || v.beta1() != 0.5
                        || bits(&v.beta0()) != bits(&derived)
                    {
                        t.violation("Vessel::builder().beta(): fields not as documented (beta0 = 2 rho A0 beta, beta1 = 1/2)", ex);
                    }
                }
                (Ok(Ok(_)), Some((k, _))) => t
                    .violation("Vessel::builder().beta() accepts invalid input", || {
                        format!("expected {k}: {}", ex())
                    }),
                (Ok(Err(e)), None) => t
                    .violation("Vessel::builder().beta() refuses valid input", || {
                        format!("{e}: {}", ex())
                    }),
                (Ok(Err(e)), Some((k, key))) if k == "beta0 = 2 rho A0 beta" => {
                    // the caller gave beta and area0, each valid; their product overflows or
                    // underflows. An error naming only `beta0` (an argument of Vessel::builder().beta0() the caller
                    // never passed) does not tell what to change.
                    let m = e.to_string();
                    if !(m.contains("`beta`")
                        || m.contains("2 rho A0 beta")
                        || m.contains("2 rho area0 beta"))
                    {
                        t.violation("Vessel::builder().beta(): 2 rho A0 beta out of range is reported as `beta0`, which the caller did not give", || {
                        format!("{}: {m}", ex())
                    });
                    }
                    let _ = key;
                }
                (Ok(Err(e)), Some((k, key))) => {
                    if !names_it(e, k, &[key.clone()]) {
                        t.violation(
                            "Vessel::builder().beta(): the error does not name the first invalid argument",
                            || format!("expected {k} ({key}), got {e}"),
                        );
                    }
                }
            }
        },
    );
    t.assert_clean();
}

#[test]
fn fuzz_series_new() {
    let strat = (
        sequence(1000),
        prop_oneof![6 => Just(None), 1 => wild_len(1000).prop_map(Some)],
        wild_f64(),
        any::<bool>(),
        prop::collection::vec(wild_f64(), 4),
        0usize..3,
    );
    let t = fuzz(
        "fuzz Series::new",
        40_000,
        14,
        strat,
        |(ts, vlen, vfill, periodic, probes, name_i), t| {
            let name = ["inlet flux", "q", "outlet pressure"][name_i];
            let vlen = vlen.unwrap_or(ts.len());
            let v: Vec<f64> = (0..vlen)
                .map(|i| if i % 7 == 3 { vfill } else { (i as f64).sin() })
                .collect();
            let r = catch(|| Series::new(name, ts.clone(), v.clone(), periodic));
            t.result("Series::new", &r);
            let expected = if ts.len() != v.len() {
                Some("sample times but".to_string())
            } else if ts.len() < 2 {
                Some("at least 2 samples".into())
            } else if let Some(i) = first_non_finite(&ts) {
                Some(format!("sample time {i}"))
            } else if let Some(i) = first_non_finite(&v) {
                Some(format!("sample value {i}"))
            } else {
                first_not_increasing(&ts)
                    .map(|i| format!("t[{}] = ", i - 1))
                    .or_else(|| {
                        (!(ts[ts.len() - 1] - ts[0]).is_finite())
                            .then(|| "span of the sample times".to_string())
                    })
            };
            let ex = || {
                format!(
                    "t {}, v {}, periodic {periodic}",
                    dbg_short(&ts),
                    dbg_short(&v)
                )
            };
            match (&r, &expected) {
                (Err(p), _) => t.violation("Series::new panics", || format!("{p}: {}", ex())),
                (Ok(Ok(s)), None) => {
                    let n = ts.len();
                    let span = ts[n - 1] - ts[0];
                    let mut probe = probes.clone();
                    probe.extend([ts[0], ts[n - 1], 0.5 * (ts[0] + ts[n - 1])]);
                    for tq in probe {
                        match catch(|| s.weights(tq)) {
                            Err(p) => t.violation("Series::weights panics", || {
                                format!("{p}: tq {tq:e}, {}", ex())
                            }),
                            Ok(Some((k, w))) => {
                                if tq.is_finite() && (k + 1 >= n || !(0.0..=1.0).contains(&w)) {
                                    if span.is_finite() && (tq - ts[0]).is_finite() {
                                        t.violation("Series::weights: an index or weight out of range for a finite time", || format!("tq {tq:e} -> ({k}, {w}): {}", ex()));
                                    } else {
                                        t.note("Series::weights: weight out of range when t_last - t_0 or t - t_0 overflows");
                                    }
                                }
                                if tq.is_nan() {
                                    t.note("Series::weights(NaN) returns Some (a NaN weight) instead of None");
                                }
                            }
                            Ok(None) => {
                                if periodic && tq.is_finite() && span.is_finite() {
                                    t.violation("Series::weights: a periodic series has no value at a finite time", || format!("tq {tq:e}: {}", ex()));
                                }
                            }
                        }
                    }
                }
                (Ok(Ok(_)), Some(k)) => t.violation("Series::new accepts invalid samples", || {
                    format!("expected {k}: {}", ex())
                }),
                (Ok(Err(e)), None) => t.violation("Series::new refuses valid samples", || {
                    format!("{e}: {}", ex())
                }),
                (Ok(Err(e)), Some(k)) => {
                    if !(matches!(e, Tg1dError::Data { .. }) && names_it(e, name, &[k.clone()])) {
                        t.violation("Series::new: the error is not a Data error naming the series and the sample", || format!("expected {k}, got {e:?}"));
                    }
                }
            }
        },
    );
    t.assert_clean();
}

#[test]
fn fuzz_windkessel_new() {
    let v = || prop_oneof![6 => log_uniform(1e-6, 1e6), 4 => wild_f64()];
    let t = fuzz(
        "fuzz Windkessel::new",
        60_000,
        15,
        (
            v(),
            v(),
            v(),
            prop_oneof![6 => -1e4..1e4f64, 4 => wild_f64()],
        ),
        |(r1, c, r2, p_out), t| {
            let r = catch(|| Windkessel::new(r1, c, r2, p_out));
            t.result("Windkessel::new", &r);
            let expected = if !(r1 >= 0.0) || !r1.is_finite() {
                Some("windkessel r1")
            } else if !(c > 0.0) || !c.is_finite() {
                Some("windkessel c")
            } else if !(r2 > 0.0) || !r2.is_finite() {
                Some("windkessel r2")
            } else if !p_out.is_finite() {
                Some("windkessel p_out")
            } else {
                None
            };
            match (&r, expected) {
                (Err(p), _) => t.violation("Windkessel::new panics", || p.clone()),
                (Ok(Ok(_)), Some(k)) => t
                    .violation("Windkessel::new accepts invalid values", || {
                        format!("expected {k}: {r1} {c} {r2} {p_out}")
                    }),
                (Ok(Err(e)), None) => {
                    t.violation("Windkessel::new refuses valid values", || e.to_string())
                }
                (Ok(Err(e)), Some(k)) if input_name(e) != Some(k) => t
                    .violation("Windkessel::new: the error names another value", || {
                        format!("expected {k}, got {e}")
                    }),
                _ => {}
            }
        },
    );
    t.assert_clean();
}

#[test]
fn fuzz_param_parse() {
    let names: Vec<String> = PARAM_NAMES
        .iter()
        .flat_map(|n| {
            [
                n.to_string(),
                n.to_uppercase(),
                format!(" {n}"),
                format!("{n}s"),
            ]
        })
        .collect();
    let strat = prop_oneof![3 => prop::sample::select(names), 3 => "[a-z0-9_ ]{0,10}", 1 => any::<String>()];
    let t = fuzz("fuzz Param::parse", 30_000, 16, strat, |s, t| {
        let r = catch(|| Param::parse(&s));
        t.result("Param::parse", &r);
        let known = PARAM_NAMES.contains(&s.as_str());
        match &r {
            Err(p) => t.violation("Param::parse panics", || p.clone()),
            Ok(Ok(p)) => {
                if !known || p.name() != s {
                    t.violation("Param::parse accepts an unknown name or renames it", || {
                        s.clone()
                    });
                }
            }
            Ok(Err(e)) => {
                if known {
                    t.violation("Param::parse refuses a known name", || s.clone());
                } else if !(input_name(e) == Some("parameter name")
                    && PARAM_NAMES.iter().all(|n| e.to_string().contains(n)))
                {
                    t.violation(
                        "Param::parse: the error does not list the known names",
                        || e.to_string(),
                    );
                }
            }
        }
    });
    t.assert_clean();
}

/// A condition for the Problem::new fuzz: (kind, times (lo factor of dt, hi factor of t_end),
/// number of samples, periodic, Windkessel values, hand-built samples).
#[derive(Clone, Debug)]
struct CondSpec {
    /// 0 flux, 1 pressure, 2 area, 3 non-reflecting, 4 Windkessel (struct literal, any values),
    /// 5 series built by hand (struct literal, any samples)
    kind: u8,
    lo: f64,
    hi: f64,
    n: usize,
    periodic: bool,
    wk: (f64, f64, f64, f64),
    raw_t: Vec<f64>,
    raw_v: Vec<f64>,
}

fn cond_spec() -> impl Strategy<Value = CondSpec> {
    (
        prop_oneof![4 => 0u8..3, 2 => Just(3u8), 2 => Just(4u8), 1 => Just(5u8)],
        prop_oneof![4 => Just(0.0), 2 => 0.0..3.0f64, 1 => wild_f64()],
        prop_oneof![4 => 1.0..2.0f64, 2 => 0.2..1.0f64, 1 => wild_f64()],
        2usize..12,
        prop::bool::weighted(0.2),
        (
            prop_oneof![3 => log_uniform(1.0, 1e4), 1 => wild_f64()],
            prop_oneof![3 => log_uniform(1e-7, 1e-3), 1 => wild_f64()],
            prop_oneof![3 => log_uniform(1e2, 1e5), 1 => wild_f64()],
            prop_oneof![3 => -1e3..1e3f64, 1 => wild_f64()],
        ),
        (sequence(12), prop::collection::vec(wild_f64(), 0..12)),
    )
        .prop_map(|(kind, lo, hi, n, periodic, wk, (raw_t, raw_v))| CondSpec {
            kind,
            lo,
            hi,
            n,
            periodic,
            wk,
            raw_t,
            raw_v,
        })
}

/// The condition, and whether it is what the constructors allow (a hand-built Windkessel may not
/// be); None for raw samples `Series::new` refuses.
fn make_condition(c: &CondSpec, dt: f64, n_steps: usize) -> Option<(Condition, bool)> {
    let t_end = dt * n_steps as f64;
    Some(match c.kind {
        0..=2 => {
            let (t0, t1) = (c.lo * dt, c.hi * t_end);
            let t: Vec<f64> = (0..c.n)
                .map(|k| t0 + (t1 - t0) * k as f64 / (c.n - 1) as f64)
                .collect();
            let v: Vec<f64> = (0..c.n).map(|k| 1.0 + 0.1 * k as f64).collect();
            let s = Series::new("s", t, v, c.periodic).ok()?;
            (
                match c.kind {
                    0 => Condition::Flux(s),
                    1 => Condition::Pressure(s),
                    _ => Condition::Area(s),
                },
                true,
            )
        }
        3 => (Condition::NonReflecting, true),
        4 => (
            Condition::Windkessel(Windkessel {
                r1: c.wk.0,
                c: c.wk.1,
                r2: c.wk.2,
                p_out: c.wk.3,
            }),
            true,
        ),
        // raw samples: Series::new refuses invalid ones (without a panic), and no other way
        // makes a Series, so only valid ones reach Problem::new
        _ => (
            Condition::Flux(Series::new("s", c.raw_t.clone(), c.raw_v.clone(), c.periodic).ok()?),
            true,
        ),
    })
}

fn windkessel_error(w: &Windkessel) -> Option<&'static str> {
    if !(w.r1 >= 0.0) || !w.r1.is_finite() {
        Some("windkessel r1")
    } else if !(w.c > 0.0) || !w.c.is_finite() {
        Some("windkessel c")
    } else if !(w.r2 > 0.0) || !w.r2.is_finite() {
        Some("windkessel r2")
    } else if !w.p_out.is_finite() {
        Some("windkessel p_out")
    } else {
        None
    }
}

#[test]
fn fuzz_problem_new() {
    let vessels: Vec<Vessel> = [2usize, 10, 40]
        .iter()
        .map(|&n| {
            let m = Mesh::uniform(0.0, 1.0, n).unwrap();
            Vessel::builder(m, vec![0.8; n + 1])
                .beta(2e5)
                .friction(1.0)
                .build()
                .unwrap()
        })
        .collect();
    let initial = (
        prop_oneof![6 => Just(0u8), 3 => Just(1u8), 1 => Just(2u8)],
        prop::collection::vec((any::<usize>(), wild_f64()), 0..3),
        prop::bool::weighted(0.5),
    );
    let strat = (
        0usize..3,
        prop_oneof![6 => log_uniform(1e-7, 1e-3), 3 => wild_f64()],
        prop_oneof![2 => Just(0usize), 20 => 1usize..60, 4 => 60usize..100_000, 1 => Just(usize::MAX), 1 => Just(usize::MAX / 3)],
        (cond_spec(), cond_spec()),
        initial,
    );
    let t = fuzz(
        "fuzz Problem::new",
        30_000,
        17,
        strat,
        move |(vi, dt, n_steps, (ci, co), (ik, inj, area_side)), t| {
            let v = vessels[vi].clone();
            let n = v.mesh().n_nodes();
            let Some((inlet, ok_in)) = make_condition(&ci, dt, n_steps) else {
                t.outcome("(series refused)", "skipped");
                return;
            };
            let Some((outlet, ok_out)) = make_condition(&co, dt, n_steps) else {
                t.outcome("(series refused)", "skipped");
                return;
            };
            let init = match ik {
                0 => None,
                _ => {
                    let len = if ik == 2 { n + 1 } else { n };
                    let mut a = vec![0.8; len];
                    let mut q = vec![0.1; n];
                    for (i, x) in &inj {
                        if area_side {
                            a[i % len] = *x;
                        } else {
                            q[i % n] = *x;
                        }
                    }
                    Some((a, q))
                }
            };
            let r = catch(|| {
                Problem::new(
                    v.clone(),
                    inlet.clone(),
                    outlet.clone(),
                    dt,
                    n_steps,
                    init.clone(),
                )
            });
            t.result("Problem::new", &r);
            let ex = || {
                format!(
                    "n {n}, dt {dt:e}, n_steps {n_steps}, inlet {}, outlet {}, initial {}",
                    dbg_short(&inlet),
                    dbg_short(&outlet),
                    dbg_short(&init)
                )
            };
            // the documented order of the checks
            let t_end = dt * n_steps as f64;
            let coverage = |place: &str, c: &Condition| -> Option<String> {
                let s = c.series()?;
                if s.periodic() || s.t().is_empty() {
                    return None;
                }
                let (t0, t1) = (s.t()[0], s.t()[s.t().len() - 1]);
                let tol = 1e-9 * (t1 - t0);
                (t0 > dt + tol || t1 < t_end - tol).then(|| format!("{place} {}", c.kind()))
            };
            let expected: Option<String> = if !(dt > 0.0) || !dt.is_finite() {
                Some("dt".into())
            } else if n_steps == 0 || n_steps > tg1d_core::model::MAX_STEPS {
                Some("n_steps".into())
            } else if !(dt * n_steps as f64).is_finite() {
                Some("dt / n_steps".into())
            } else if matches!(inlet, Condition::Windkessel(_)) {
                Some("inlet".into())
            } else if let Some(k) = match &outlet {
                Condition::Windkessel(w) => windkessel_error(w),
                _ => None,
            } {
                Some(k.into())
            } else if let Some(k) =
                coverage("inlet", &inlet).or_else(|| coverage("outlet", &outlet))
            {
                Some(k)
            } else if let Some((a, q)) = &init {
                if a.len() != n {
                    Some("initial area".into())
                } else if q.len() != n {
                    Some("initial flux".into())
                } else if a.iter().any(|x| !(*x > 0.0) || !x.is_finite()) {
                    Some("initial area".into())
                } else if q.iter().any(|x| !x.is_finite()) {
                    Some("initial flux".into())
                } else {
                    None
                }
            } else {
                None
            };
            let valid_parts = ok_in && ok_out;
            match (&r, &expected) {
                (Err(p), _) => t.violation("Problem::new panics", || format!("{p}: {}", ex())),
                (Ok(Ok(p)), None) => {
                    if !valid_parts {
                        t.violation(
                            "Problem::new accepts a hand-built Series that Series::new refuses",
                            ex,
                        );
                    }
                    // an accepted problem must run without panicking (short runs only)
                    if n_steps <= 60 {
                        if let Err(pm) = catch(|| simulate(p, 1)) {
                            t.violation(
                                "simulate panics on a problem Problem::new accepted",
                                || format!("{pm}: {}", ex()),
                            );
                        }
                    }
                }
                (Ok(Ok(_)), Some(k)) => t.violation("Problem::new accepts invalid input", || {
                    format!("expected {k}: {}", ex())
                }),
                (Ok(Err(e)), None) => {
                    // a run too long to hold in memory may be refused, naming n_steps
                    let too_long = n_steps > 1_000_000_000 && input_name(e) == Some("n_steps");
                    if valid_parts && !too_long {
                        t.violation("Problem::new refuses valid input", || {
                            format!("{e}: {}", ex())
                        });
                    }
                }
                (Ok(Err(e)), Some(k)) => {
                    if input_name(e) != Some(k.as_str()) && valid_parts {
                        t.violation(
                            "Problem::new: the error does not name the first invalid argument",
                            || format!("expected {k}, got {e}"),
                        );
                    }
                }
            }
        },
    );
    t.assert_clean();
}

#[test]
fn fuzz_observations_new() {
    let p = tg1d_tests::small_problem(0.5, tg1d_tests::Ends::FluxPressure, 30);
    let t_end = p.dt() * p.n_steps() as f64;
    let pos = |lo: f64, hi: f64| prop_oneof![8 => lo..hi, 1 => wild_f64()];
    let strat = (
        (
            prop_oneof![1 => Just(0usize), 10 => 1usize..6],
            prop_oneof![1 => Just(0usize), 10 => 1usize..8],
        ),
        (
            prop::collection::vec(pos(-0.1, 2.1), 6),
            prop::collection::vec(pos(-1e-5, t_end * 1.05), 8),
        ),
        (
            prop_oneof![8 => Just(None), 1 => (0usize..60).prop_map(Some)],
            prop::collection::vec(
                prop_oneof![6 => 0.5..1.0f64, 1 => Just(f64::NAN), 1 => wild_f64()],
                48,
            ),
        ),
        (
            prop_oneof![8 => Just(None), 1 => (0usize..60).prop_map(Some)],
            prop::collection::vec(
                prop_oneof![6 => -5.0..5.0f64, 1 => Just(f64::NAN), 1 => wild_f64()],
                48,
            ),
        ),
        (
            prop_oneof![4 => Just(Some(1usize)), 4 => Just(None), 1 => (0usize..60).prop_map(Some)],
            prop::collection::vec(prop_oneof![8 => 0.0..10.0f64, 1 => wild_f64()], 48),
        ),
        (
            prop_oneof![4 => Just(Some(1usize)), 4 => Just(None), 1 => (0usize..60).prop_map(Some)],
            prop::collection::vec(prop_oneof![8 => 0.0..10.0f64, 1 => wild_f64()], 48),
        ),
    );
    let t = fuzz(
        "fuzz Observations::new (and the misfit of what it accepts)",
        30_000,
        18,
        strat,
        move |((nz, nt), (zs, ts), (al, av), (fl, fv), (wal, wav), (wfl, wfv)), t| {
            let take = |v: &Vec<f64>, n: usize| -> Vec<f64> {
                v.iter().cycle().take(n).cloned().collect()
            };
            let nd = nz * nt;
            let (z, tt) = (take(&zs, nz), take(&ts, nt));
            let area = take(&av, al.unwrap_or(nd));
            let flux = take(&fv, fl.unwrap_or(nd));
            let wa = take(&wav, wal.unwrap_or(nd));
            let wq = take(&wfv, wfl.unwrap_or(nd));
            let r = catch(|| {
                Observations::new(
                    z.clone(),
                    tt.clone(),
                    area.clone(),
                    flux.clone(),
                    wa.clone(),
                    wq.clone(),
                )
            });
            t.result("Observations::new", &r);
            let data = |name: &str, d: &[f64]| -> Option<String> {
                if d.len() != nd {
                    Some(format!("observations {name}"))
                } else {
                    d.iter()
                        .any(|x| x.is_infinite())
                        .then(|| format!("observations {name}"))
                }
            };
            let weights = |name: &str, w: &[f64]| -> Option<String> {
                let w = if w.len() == 1 {
                    vec![w[0]; nd]
                } else {
                    w.to_vec()
                };
                (w.len() != nd || w.iter().any(|x| !(*x >= 0.0) || !x.is_finite()))
                    .then(|| name.to_string())
            };
            let expected = if nz == 0 || nt == 0 {
                Some("observations".to_string())
            } else if first_non_finite(&z).is_some() {
                Some("observations z".into())
            } else if first_non_finite(&tt).is_some() {
                Some("observations t".into())
            } else {
                data("area", &area)
                    .or_else(|| data("flux", &flux))
                    .or_else(|| weights("weight_area", &wa))
                    .or_else(|| weights("weight_flux", &wq))
            };
            let ex = || {
                format!(
                    "z {z:?} t {tt:?} area {} flux {} wa {} wq {}",
                    dbg_short(&area),
                    dbg_short(&flux),
                    dbg_short(&wa),
                    dbg_short(&wq)
                )
            };
            match (&r, &expected) {
                (Err(pm), _) => {
                    t.violation("Observations::new panics", || format!("{pm}: {}", ex()))
                }
                (Ok(Ok(o)), None) => {
                    if o.weight_area().len() != nd || o.weight_flux().len() != nd {
                        t.violation(
                            "Observations::new: weights not expanded to one per datum",
                            ex,
                        );
                    }
                    match catch(|| misfit(&p, o)) {
                        Err(pm) => t.violation(
                            "misfit panics on observations Observations::new accepted",
                            || format!("{pm}: {}", ex()),
                        ),
                        Ok(Ok(m)) => {
                            t.outcome("misfit of the accepted", "Ok");
                            if !m.j.is_finite() {
                                t.violation("misfit of accepted observations: J overflows to inf / NaN (finite data or weights whose squares overflow)", || {
                                format!("{m:?}: {}", ex())
                            });
                            } else if !m.j_rel.is_finite() {
                                t.violation("misfit of accepted observations: J_rel NaN in Ok (no datum with weight > 0)", || format!("{m:?}: {}", ex()));
                            }
                        }
                        Ok(Err(e)) => t.outcome("misfit of the accepted", variant(&e)),
                    }
                }
                (Ok(Ok(_)), Some(k)) => t
                    .violation("Observations::new accepts invalid input", || {
                        format!("expected {k}: {}", ex())
                    }),
                (Ok(Err(e)), None) => {
                    // data or weights so large that J overflows, or nothing measured with a weight > 0,
                    // may be refused, naming the data or the weights
                    let big = |v: &[f64]| v.iter().any(|x| x.is_finite() && x.abs() > 1e150);
                    let nothing = (0..nd).all(|k| {
                        let w = |v: &[f64]| if v.len() == 1 { v[0] } else { v[k] };
                        !(area[k].is_finite() && w(&wa) > 0.0)
                            && !(flux[k].is_finite() && w(&wq) > 0.0)
                    });
                    let named = matches!(input_name(e), Some(n) if n.starts_with("observations") || n.starts_with("weight"));
                    if !((big(&area) || big(&flux) || big(&wa) || big(&wq) || nothing) && named) {
                        t.violation("Observations::new refuses valid input", || {
                            format!("{e}: {}", ex())
                        });
                    }
                }
                (Ok(Err(e)), Some(k)) => {
                    if input_name(e) != Some(k.as_str()) {
                        t.violation(
                            "Observations::new: the error does not name the first invalid argument",
                            || format!("expected {k}, got {e}"),
                        );
                    }
                }
            }
        },
    );
    t.assert_clean();
}

/// Bounds, starts and options of `estimate`, fuzzed on two tiny problems.
#[test]
fn fuzz_estimate_bounds() {
    let mk = |wk: bool| {
        let m = Mesh::from_nodes(vec![0.0, 0.3, 0.55, 1.0]).unwrap();
        let t_end = 5.0 * 2e-5;
        let q = Series::new("q", vec![0.0, t_end], vec![1.0, 3.0], false).unwrap();
        if wk {
            let v = Vessel::builder(m, vec![0.8, 0.75, 0.7, 0.72])
                .beta0(vec![3e5, 3.2e5, 3.1e5, 3e5])
                .beta1(0.55)
                .alpha(1.1)
                .friction(0.8)
                .external_pressure(10.0)
                .build()
                .unwrap();
            let w = Windkessel::new(1500.0, 3e-5, 2e4, 30.0).unwrap();
            Problem::new(
                v,
                Condition::Area(
                    Series::new("a", vec![0.0, t_end], vec![0.8, 0.81], false).unwrap(),
                ),
                Condition::Windkessel(w),
                2e-5,
                5,
                None,
            )
            .unwrap()
        } else {
            let v = Vessel::builder(m, vec![0.8, 0.75, 0.7, 0.72])
                .beta(2e5)
                .alpha(1.1)
                .friction(0.8)
                .external_pressure(10.0)
                .build()
                .unwrap();
            let pr = Series::new("p", vec![0.0, t_end], vec![10.0, 500.0], false).unwrap();
            Problem::new(
                v,
                Condition::Flux(q),
                Condition::Pressure(pr),
                2e-5,
                5,
                None,
            )
            .unwrap()
        }
    };
    let problems = [mk(false), mk(true)];
    let obs = Observations::new(
        vec![0.1, 0.55, 1.0],
        vec![0.0, 4e-5, 1e-4],
        vec![0.79; 9],
        vec![0.5; 9],
        vec![1.0],
        vec![0.1],
    )
    .unwrap();
    let bound_vec = prop_oneof![6 => prop::collection::vec(wild_f64(), 1..2), 2 => prop::collection::vec(wild_f64(), 0..6)];
    // a block: (name index, any name?, sane bounds around the current value?, u1, u2, one value
    // for all?, wild lo, wild hi, injection into the sane bounds)
    let block = (
        (
            0usize..1000,
            prop::bool::weighted(0.2),
            prop::bool::weighted(0.5),
            0.0..1.0f64,
            0.0..1.0f64,
            any::<bool>(),
        ),
        (
            bound_vec.clone(),
            bound_vec,
            prop_oneof![2 => Just(None), 1 => (any::<bool>(), any::<usize>(), wild_f64()).prop_map(Some)],
        ),
    );
    let strat = (
        (0usize..2, prop::collection::vec(block, 0..=3)),
        (
            prop_oneof![4 => Just(None), 2 => prop::collection::vec(wild_f64(), 0..8).prop_map(Some)],
            0u64..3,
            0u8..3,
            (0u8..4, wild_f64()),
        ),
        (
            prop_oneof![6 => 1usize..12, 1 => Just(0usize)],
            prop_oneof![6 => 1usize..21, 1 => Just(0usize)],
            prop_oneof![6 => Just(1e-8), 1 => wild_f64()],
            prop_oneof![6 => Just(1e-10), 1 => wild_f64()],
        ),
    );
    let t = fuzz(
        "fuzz estimate's bounds, start and options (tiny problems)",
        12_000,
        19,
        strat,
        move |((pi, blocks), (x0, max_iter, gs, reg), (maxcor, maxls, gtol, ftol)), t| {
            let p = &problems[pi];
            let appl: Vec<&str> = PARAM_NAMES
                .iter()
                .copied()
                .filter(|n| applicable(n, p))
                .collect();
            let mut names: Vec<String> = Vec::new();
            let mut bounds: Vec<Bounds> = Vec::new();
            for ((i, any, sane, u1, u2, one), (wlo, whi, inj)) in &blocks {
                let nm = if *any {
                    PARAM_NAMES[i % PARAM_NAMES.len()]
                } else {
                    match (0..appl.len())
                        .map(|k| appl[(i + k) % appl.len()])
                        .find(|nm| !names.iter().any(|x| x == nm))
                    {
                        Some(nm) => nm,
                        None => continue,
                    }
                };
                let (mut lo, mut hi) = if *sane {
                    make_bounds(0, *one, *u1, *u2, &block_values(nm, p))
                } else {
                    (wlo.clone(), whi.clone())
                };
                if let (true, Some((side, k, v))) = (*sane, inj) {
                    let b = if *side { &mut lo } else { &mut hi };
                    let m = b.len();
                    b[k % m] = *v;
                }
                names.push(nm.to_string());
                bounds.push(Bounds {
                    param: Param::parse(nm).unwrap(),
                    lo,
                    hi,
                });
            }
            let opts = EstimateOptions {
                max_iter,
                gtol,
                ftol,
                maxcor,
                maxls,
                global_search: match gs {
                    0 => GlobalSearch::Off,
                    1 => GlobalSearch::Auto,
                    _ => GlobalSearch::Scan(3),
                },
                regularization: match reg.0 {
                    0 => Regularization::None,
                    1 => Regularization::Auto,
                    2 => Regularization::Smooth(reg.1),
                    _ => Regularization::Identity(reg.1),
                },
                ..Default::default()
            };
            let ex = |w: &str| {
                format!("{w}; problem {pi}, names {names:?}, bounds {bounds:?}, x0 {x0:?}, opts {opts:?}")
            };
            check_estimate(
                p,
                &obs,
                &names,
                &bounds,
                x0.clone(),
                &opts,
                None,
                false,
                t,
                &ex,
            );
        },
    );
    t.assert_clean();
}
