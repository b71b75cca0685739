//! ADAN56 (Boileau 2015, openBF's mesh and dt): seconds per cardiac cycle of the forward run,
//! its node-step rate against one vessel with as many nodes in the same run, and (with
//! `grad`) the gradient of a one-cycle misfit against its forward.
//!
//!     cargo run --release -p tg1d-benches --bin adan56 [-- REPS [grad|two|ten]]
//!
//! `two`: one cycle on one core against two cores (`tg1d_core::forward::parallel`),
//! alternated, on openBF's mesh and on the balanced one. `ten`: the gradient through ten
//! cycles from rest inside 1 GiB (with `TG1D_THREADS=2` on two cores), its memory and time.
use std::hint::black_box;
use std::path::Path;
use std::time::Instant;
use tg1d_benches::{net_node_steps, net_obs, net_single_dt};
use tg1d_core::adjoint::{gradient_network_beta1, misfit_network};
use tg1d_core::forward::net::NetSetup;
use tg1d_core::openbf;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let reps: usize = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/openbf/adan56.yaml");
    let p = openbf::load(&path, None, Some(1)).expect("ADAN56 loads");
    let s = NetSetup::new(&p).unwrap();
    let nodes = s.n_nodes();
    println!(
        "ADAN56: {} vessels, {} junctions, {} nodes, dt {:.3e} s, {} steps per cycle, fused passes: {}",
        p.network().len(),
        p.network().junctions().len(),
        nodes,
        p.dt(),
        p.n_steps(),
        s.fused()
    );
    let one = net_single_dt(nodes - 1, p.n_steps(), p.dt());
    let (on, oo) = (net_obs(&p), net_obs(&one));
    let on: Vec<_> = on.iter().map(|(v, o)| (*v, o)).collect();
    let oo: Vec<_> = oo.iter().map(|(v, o)| (*v, o)).collect();
    let time = |f: &dyn Fn()| {
        let t0 = Instant::now();
        f();
        t0.elapsed().as_secs_f64()
    };
    let (mut tn, mut to) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..reps {
        tn = tn.min(time(&|| {
            black_box(misfit_network(&p, &on).unwrap());
        }));
        to = to.min(time(&|| {
            black_box(misfit_network(&one, &oo).unwrap());
        }));
    }
    let (rn, ro) = (
        net_node_steps(&p) / tn * 1e-6,
        net_node_steps(&one) / to * 1e-6,
    );
    println!(
        "one cycle: {tn:.3} s ({rn:.1} M node-steps/s); one vessel of {nodes} nodes: {ro:.1} M node-steps/s; network / vessel = {:.3}",
        rn / ro
    );
    if a.get(2).map(String::as_str) == Some("two") {
        use tg1d_core::forward::parallel::set_threads;
        let bal = openbf::load_model_with(
            &path,
            &openbf::LoadOptions {
                n_cycles: Some(1),
                mesh: openbf::MeshRule::Balanced,
                ..Default::default()
            },
        )
        .expect("ADAN56 loads")
        .problem;
        let ob = net_obs(&bal);
        let ob: Vec<_> = ob.iter().map(|(v, o)| (*v, o)).collect();
        for (name, pr, o) in [("openBF mesh", &p, &on), ("balanced mesh", &bal, &ob)] {
            let (mut t1, mut t2) = (f64::INFINITY, f64::INFINITY);
            for _ in 0..reps {
                set_threads(1).unwrap();
                t1 = t1.min(time(&|| {
                    black_box(misfit_network(pr, o).unwrap());
                }));
                set_threads(2).unwrap();
                t2 = t2.min(time(&|| {
                    black_box(misfit_network(pr, o).unwrap());
                }));
            }
            set_threads(1).unwrap();
            println!(
                "{name} ({} nodes): one core {t1:.3} s, two cores {t2:.3} s per cycle: {:.2} x",
                NetSetup::new(pr).unwrap().n_nodes(),
                t1 / t2
            );
        }
        // the gradient (256 MiB), one core against two, with the forwards of the same run
        let mask = vec![false; p.network().len()];
        let (mut f1, mut f2, mut g1, mut g2) =
            (f64::INFINITY, f64::INFINITY, f64::INFINITY, f64::INFINITY);
        for _ in 0..reps {
            for (t, f, g) in [(1, &mut f1, &mut g1), (2, &mut f2, &mut g2)] {
                set_threads(t).unwrap();
                *f = f.min(time(&|| {
                    black_box(misfit_network(&p, &on).unwrap());
                }));
                *g = g.min(time(&|| {
                    black_box(gradient_network_beta1(&p, &on, Some(256 << 20), &mask).unwrap());
                }));
            }
        }
        set_threads(1).unwrap();
        println!(
            "gradient (every input but beta1, 256 MiB): one core {g1:.3} s = {:.2} forwards, two cores {g2:.3} s = {:.2} two-core forwards; two / one core: {:.2} x",
            g1 / f1,
            g2 / f2,
            g1 / g2
        );
    }
    if a.get(2).map(String::as_str) == Some("ten") {
        let p10 = openbf::load(&path, None, Some(10)).expect("ADAN56 loads");
        let o10 = net_obs(&p10);
        let o10: Vec<_> = o10.iter().map(|(v, o)| (*v, o)).collect();
        let mask = vec![false; p10.network().len()];
        let tf = time(&|| {
            black_box(misfit_network(&p10, &o10).unwrap());
        });
        let t0 = Instant::now();
        let (m, g, st) = gradient_network_beta1(&p10, &o10, Some(1 << 30), &mask).unwrap();
        let tg = t0.elapsed().as_secs_f64();
        let finite = g
            .iter()
            .all(|v| v.beta0.iter().chain(&v.windkessel).all(|x| x.is_finite()));
        println!(
            "ten cycles ({} steps), 1 GiB: forward {tf:.1} s, gradient {tg:.1} s = {:.2} forwards; J {:.6e}; \
             {} slots of {} states, {:.0} MiB held ({:.0} MiB schedule), {} steps recomputed ({:.2} forwards); finite: {finite}",
            p10.n_steps(),
            tg / tf,
            m.j,
            st.slots,
            p10.n_steps(),
            st.bytes_held as f64 / (1 << 20) as f64,
            st.schedule_bytes as f64 / (1 << 20) as f64,
            st.recomputed_steps,
            st.recomputed_steps as f64 / p10.n_steps() as f64
        );
    }
    if a.get(2).map(String::as_str) == Some("grad") {
        let mask = vec![false; p.network().len()];
        let mut tg = f64::INFINITY;
        for _ in 0..reps {
            tg = tg.min(time(&|| {
                black_box(gradient_network_beta1(&p, &on, Some(256 << 20), &mask).unwrap());
            }));
        }
        println!(
            "gradient (every input but beta1, 256 MiB): {tg:.3} s = {:.2} forwards",
            tg / tn
        );
    }
}
