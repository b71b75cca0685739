//! Clinical data as misfit terms (docs/model.md §5.1): cuff systolic and diastolic pressure (a
//! soft maximum and minimum of the pressure over a time window), mean flow over a window, and
//! the flow split between two sites (the ratio of their mean flows).
//!
//! Every term is a smooth function of a few *window integrals* of the state, each a sum over
//! the steps of the window of one function of `U^n` at one site. The forward sweep accumulates
//! the integrals; [`ClinicalOp::finish`] evaluates the terms and, from their residuals, the
//! adjoint seed `d J / d(site value)` of every site; the backward sweep then adds, at every
//! step of a window, `seed x d(site value)/d(U^n)` ([`ClinicalOp::add_source`]). The seeds
//! are known after the forward sweep, before the backward one, so this works with any
//! checkpoint schedule.
//!
//! The data live in [`Observations::clinical`](crate::observe::Observations) (one vessel's set:
//! its sites are that vessel's; a flow split may take its reference site in another vessel),
//! so every entry point that takes observations takes clinical data too.

use crate::error::{Result, Tg1dError};
use crate::forward::net::NetSetup;
use crate::forward::Setup;
use serde::{Deserialize, Serialize};

/// 1 mmHg in dyn/cm².
pub const MMHG: f64 = 1333.22;

/// The default sharpness of the soft maximum and minimum: `10 / mmHg` (in cm²/dyn). With it
/// the soft values sit 0.3–0.5 mmHg inside the true extremes of a physiological pulse
/// (docs/model.md §5.1, measured by `tests/tests/clinical.rs`).
pub const DEFAULT_SHARPNESS: f64 = 10.0 / MMHG;

/// Cuff systolic and diastolic pressure at section `z` of the vessel over the window
/// `[t0, t1]` (one cardiac cycle, say): the model values are the soft maximum and the soft
/// minimum of the site's pressure over the steps of the window,
/// `(1/k) log( sum_n w_n exp(k P_n) / sum_n w_n )` with `k = sharpness` (and `-sharpness` for
/// the minimum), `w_n` the trapezoid weights of the steps. NaN = not measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CuffPressure {
    /// section
    pub z: f64,
    /// time window `(t0, t1)`
    pub window: (f64, f64),
    /// systolic pressure (dyn/cm²), NaN = not measured
    pub systolic: f64,
    /// diastolic pressure (dyn/cm²), NaN = not measured
    pub diastolic: f64,
    /// weight of the systolic value
    pub weight_systolic: f64,
    /// weight of the diastolic value
    pub weight_diastolic: f64,
    /// `k` of the soft maximum, in 1 / pressure units (cm²/dyn); see [`DEFAULT_SHARPNESS`]
    pub sharpness: f64,
}

/// Mean flow at section `z` over the window `[t0, t1]`: the trapezoid time average of `Q` over
/// the steps of the window. NaN = not measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeanFlow {
    /// section
    pub z: f64,
    /// time window `(t0, t1)`
    pub window: (f64, f64),
    /// mean flow (cm³/s), NaN = not measured
    pub value: f64,
    /// weight
    pub weight: f64,
}

/// Flow split: the mean flow at section `z` of this vessel divided by the mean flow at
/// `reference_z` of `reference_vessel` (None: this vessel), both over the window `[t0, t1]`.
/// NaN = not measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FlowSplit {
    /// section
    pub z: f64,
    /// the reference site's vessel (None: the set's vessel)
    #[serde(default)]
    pub reference_vessel: Option<String>,
    /// the reference site's section
    pub reference_z: f64,
    /// time window `(t0, t1)`
    pub window: (f64, f64),
    /// the measured fraction `mean Q(z) / mean Q(reference)`, NaN = not measured
    pub fraction: f64,
    /// weight
    pub weight: f64,
}

/// One clinical datum of a vessel's observation set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Clinical {
    /// systolic / diastolic pressure
    Cuff(CuffPressure),
    /// mean flow
    MeanFlow(MeanFlow),
    /// flow split
    FlowSplit(FlowSplit),
}

fn finite(name: &str, what: &str, v: f64) -> Result<()> {
    if !v.is_finite() {
        return Err(Tg1dError::input(
            name,
            format!("{what} is {v} -- give a finite value"),
        ));
    }
    Ok(())
}

fn datum(name: &str, what: &str, v: f64) -> Result<()> {
    if v.is_infinite() {
        return Err(Tg1dError::input(
            name,
            format!("{what} is {v} -- use NaN for a value not measured"),
        ));
    }
    Ok(())
}

fn weight(name: &str, what: &str, w: f64) -> Result<()> {
    if !(w >= 0.0) || !w.is_finite() {
        return Err(Tg1dError::input(
            name,
            format!("{what} must be finite and >= 0; got {w}"),
        ));
    }
    Ok(())
}

fn window(name: &str, w: (f64, f64)) -> Result<()> {
    if !w.0.is_finite() || !w.1.is_finite() || !(w.0 < w.1) {
        return Err(Tg1dError::input(
            name,
            format!(
                "t_window ({}, {}) must be two finite times with t0 < t1",
                w.0, w.1
            ),
        ));
    }
    Ok(())
}

impl Clinical {
    /// What it is, for messages: `"cuff pressure"`, `"mean flow"`, `"flow split"`.
    pub fn kind(&self) -> &'static str {
        match self {
            Clinical::Cuff(_) => "cuff pressure",
            Clinical::MeanFlow(_) => "mean flow",
            Clinical::FlowSplit(_) => "flow split",
        }
    }

    /// The name of item `k` in messages: `"cuff pressure 0 at z = 2.5"`.
    pub fn label(&self, k: usize) -> String {
        let z = match self {
            Clinical::Cuff(c) => c.z,
            Clinical::MeanFlow(m) => m.z,
            Clinical::FlowSplit(f) => f.z,
        };
        format!("{} {k} at z = {z}", self.kind())
    }

    /// Check the values (not the places: [`ClinicalOp::new`] checks them against the run).
    pub fn validate(&self, k: usize) -> Result<()> {
        let l = self.label(k);
        match self {
            Clinical::Cuff(c) => {
                finite(&l, "z", c.z)?;
                window(&l, c.window)?;
                datum(&l, "systolic", c.systolic)?;
                datum(&l, "diastolic", c.diastolic)?;
                weight(&l, "weight_systolic", c.weight_systolic)?;
                weight(&l, "weight_diastolic", c.weight_diastolic)?;
                if !(c.sharpness > 0.0) || !c.sharpness.is_finite() {
                    return Err(Tg1dError::input(
                        &l,
                        format!(
                            "sharpness must be finite and > 0 (in 1/(dyn/cm^2); the default is 10/mmHg = {DEFAULT_SHARPNESS:e}); got {}",
                            c.sharpness
                        ),
                    ));
                }
                if c.systolic < c.diastolic {
                    return Err(Tg1dError::input(
                        &l,
                        format!(
                            "systolic {} is below diastolic {} -- swapped?",
                            c.systolic, c.diastolic
                        ),
                    ));
                }
            }
            Clinical::MeanFlow(m) => {
                finite(&l, "z", m.z)?;
                window(&l, m.window)?;
                datum(&l, "value", m.value)?;
                weight(&l, "weight", m.weight)?;
            }
            Clinical::FlowSplit(f) => {
                finite(&l, "z", f.z)?;
                finite(&l, "reference_z", f.reference_z)?;
                window(&l, f.window)?;
                datum(&l, "fraction", f.fraction)?;
                weight(&l, "weight", f.weight)?;
            }
        }
        Ok(())
    }

    /// Number of data measured (finite with a positive weight).
    pub fn measured(&self) -> usize {
        let m = |d: f64, w: f64| usize::from(d.is_finite() && w > 0.0);
        match self {
            Clinical::Cuff(c) => {
                m(c.systolic, c.weight_systolic) + m(c.diastolic, c.weight_diastolic)
            }
            Clinical::MeanFlow(x) => m(x.value, x.weight),
            Clinical::FlowSplit(f) => m(f.fraction, f.weight),
        }
    }
}

/// The element and the weight of its right node for section `zj` of a vessel (a section
/// within `1e-9` of an element size from a node is that node); None outside the vessel.
pub(crate) fn locate_section(zj: f64, s: &Setup) -> Option<(usize, f64)> {
    let z = &s.z;
    let n = s.n;
    let tol = 1e-9 * (z[n - 1] - z[0]);
    if !(zj >= z[0] - tol && zj <= z[n - 1] + tol) {
        return None;
    }
    let zc = zj.clamp(z[0], z[n - 1]);
    let e = z.partition_point(|&v| v <= zc).clamp(1, n - 1) - 1;
    let (k, f) = crate::observe::snap((zc - z[e]) / s.h[e]);
    Some(if f == 0.0 {
        let i = e + k;
        if i == n - 1 {
            (n - 2, 1.0)
        } else {
            (i, 0.0)
        }
    } else {
        (e, f)
    })
}

/// What a site integrates.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    /// `sum w_n Q_n`
    Flow,
    /// `log sum w_n exp(k P_n)` (k > 0: soft maximum, k < 0: soft minimum)
    Soft(f64),
}

/// One window integral at one site of one vessel.
#[derive(Clone, Debug)]
struct Site {
    v: usize,
    /// the index of the observation set it came from, and its section
    set: usize,
    z: f64,
    e: usize,
    s: f64,
    /// first and last step of the window
    lo: usize,
    hi: usize,
    dt: f64,
    /// `sum_n w_n = (hi - lo) dt`
    span: f64,
    kind: Kind,
    /// wall law at nodes e, e + 1: (A0, beta0); beta1, Pext
    law: [(f64, f64); 2],
    beta1: f64,
    pext: f64,
    /// running maximum of `k P_n` (soft sites) and the accumulated sum
    m: f64,
    acc: f64,
    /// the site's value after `finish`, and the log-sum-exp `L` of a soft site
    value: f64,
    lse: f64,
    /// `dJ / d value`
    bar: f64,
}

impl Site {
    /// Trapezoid weight of step n (0 outside the window).
    #[inline]
    fn w(&self, n: usize) -> f64 {
        if n < self.lo || n > self.hi {
            0.0
        } else if n == self.lo || n == self.hi {
            0.5 * self.dt
        } else {
            self.dt
        }
    }

    #[inline]
    fn node_pressure(&self, j: usize, a: f64) -> f64 {
        let (a0, b0) = self.law[j];
        self.pext + crate::wall_law::psi(a, a0, b0, self.beta1)
    }

    /// `d P / d(A, A0, beta0, beta1)` at node `e + j`.
    #[inline]
    fn node_pressure_grad(&self, j: usize, a: f64) -> [f64; 4] {
        let (a0, b0) = self.law[j];
        let b1 = self.beta1;
        let r = a / a0;
        let p = crate::wall_law::pow_b1(r, b1);
        [b0 * b1 * p / a, -b0 * b1 * p / a0, p - 1.0, b0 * p * r.ln()]
    }

    /// The integrand's argument at step n: `Q` (flow) or `P` (soft) at the site.
    #[inline]
    fn sample(&self, a: &[f64], q: &[f64]) -> f64 {
        let (e, s) = (self.e, self.s);
        match self.kind {
            Kind::Flow => (1.0 - s) * q[e] + s * q[e + 1],
            Kind::Soft(_) => {
                (1.0 - s) * self.node_pressure(0, a[e]) + s * self.node_pressure(1, a[e + 1])
            }
        }
    }

    /// Its tangent.
    #[inline]
    fn sample_tangent(
        &self,
        a: &[f64],
        da: &[f64],
        dq: &[f64],
        dpar: (&[f64], &[f64], f64),
    ) -> f64 {
        let (e, s) = (self.e, self.s);
        match self.kind {
            Kind::Flow => (1.0 - s) * dq[e] + s * dq[e + 1],
            Kind::Soft(_) => {
                let mut out = 0.0;
                for (j, wi) in [(0, 1.0 - s), (1, s)] {
                    let i = e + j;
                    let d = self.node_pressure_grad(j, a[i]);
                    out +=
                        wi * (d[0] * da[i] + d[1] * dpar.0[i] + d[2] * dpar.1[i] + d[3] * dpar.2);
                }
                out
            }
        }
    }
}

/// Online log-sum-exp: `(m, acc)` holds `sum = exp(m) acc`; add `w exp(x)`, rescaling `t` (a
/// tangent sum kept on the same scale) with it.
#[inline]
fn lse_push(m: &mut f64, acc: &mut f64, t: Option<&mut f64>, x: f64, w: f64) -> f64 {
    if *acc == 0.0 {
        *m = x;
        *acc = w;
        return 1.0;
    }
    if x > *m {
        let r = (*m - x).exp();
        *acc = *acc * r + w;
        if let Some(t) = t {
            *t *= r;
        }
        *m = x;
        1.0
    } else {
        let e = (x - *m).exp();
        *acc += w * e;
        e
    }
}

/// What a clinical model value is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Quantity {
    /// a cuff's systolic pressure (soft maximum)
    Systolic,
    /// a cuff's diastolic pressure (soft minimum)
    Diastolic,
    /// a mean flow
    MeanFlow,
    /// a flow split (a ratio of mean flows)
    FlowSplit,
}

impl Quantity {
    /// Its name: "systolic", "diastolic", "mean_flow", "flow_split".
    pub fn name(self) -> &'static str {
        match self {
            Quantity::Systolic => "systolic",
            Quantity::Diastolic => "diastolic",
            Quantity::MeanFlow => "mean_flow",
            Quantity::FlowSplit => "flow_split",
        }
    }
}

/// One measured clinical value as a row of the Gauss–Newton matrix: where it is, what it is,
/// and its misfit weight `w` (the term is `1/2 w^2 (f - d)^2`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClinicalRow {
    /// the vessel of its site (of the numerator's, for a flow split)
    pub vessel: usize,
    /// the index of its observation set in the list given
    pub set: usize,
    /// its section (of the numerator's, for a flow split)
    pub z: f64,
    /// what it is
    pub quantity: Quantity,
    /// its weight
    pub weight: f64,
    /// the measured value `d`
    #[serde(default)]
    pub datum: f64,
}

/// A misfit term: `1/2 w^2 (f - d)^2` with `f` one site's value or the ratio of two.
#[derive(Clone, Debug)]
enum Term {
    Value {
        site: usize,
        d: f64,
        w2: f64,
        quantity: Quantity,
    },
    Ratio {
        num: usize,
        den: usize,
        d: f64,
        w2: f64,
        label: String,
    },
}

/// The clinical terms of a run, bound to its vessels.
#[derive(Clone, Debug)]
pub struct ClinicalOp {
    /// the observation set being bound (while building)
    set: usize,
    sites: Vec<Site>,
    terms: Vec<Term>,
    /// residuals `w^2 (f - d)` after `finish`, and the term values
    res: Vec<f64>,
    values: Vec<f64>,
    denom: f64,
}

impl ClinicalOp {
    /// Bind the clinical items of the observation sets `(vessel, items)`; None when there are
    /// none. Errors name the item, its vessel (in a network) and what is wrong.
    pub(crate) fn new(s: &NetSetup, sets: &[(usize, &[Clinical])]) -> Result<Option<ClinicalOp>> {
        if sets.iter().all(|(_, c)| c.is_empty()) {
            return Ok(None);
        }
        let nv = s.n_vessels();
        let mut op = ClinicalOp {
            set: 0,
            sites: Vec::new(),
            terms: Vec::new(),
            res: Vec::new(),
            values: Vec::new(),
            denom: 0.0,
        };
        for (set, &(v, items)) in sets.iter().enumerate() {
            op.set = set;
            for (k, item) in items.iter().enumerate() {
                let in_v = |e: Tg1dError| e.in_vessel(&s.names[v], nv);
                item.validate(k).map_err(in_v)?;
                op.bind(s, v, k, item).map_err(in_v)?;
            }
        }
        op.res = vec![0.0; op.terms.len()];
        op.values = vec![0.0; op.terms.len()];
        Ok(Some(op))
    }

    fn site(
        &mut self,
        s: &NetSetup,
        v: usize,
        label: &str,
        z: f64,
        win: (f64, f64),
        kind: Kind,
    ) -> Result<usize> {
        let st = s.vessel(v);
        let (e, f) = locate_section(z, st).ok_or_else(|| {
            Tg1dError::input(
                label,
                format!(
                    "z = {z} lies outside the vessel [{}, {}] -- measure inside the mesh",
                    st.z[0],
                    st.z[st.n - 1]
                ),
            )
        })?;
        let t_end = st.n_steps as f64 * st.dt;
        if win.0 < -1e-9 * st.dt || win.1 > t_end + 1e-9 * st.dt {
            return Err(Tg1dError::input(
                label,
                format!(
                    "t_window ({:e}, {:e}) is not inside the run [0, {t_end:e}] -- measure within the run or lengthen it",
                    win.0, win.1
                ),
            ));
        }
        let lo = ((win.0 / st.dt) - 1e-9).ceil().max(0.0) as usize;
        let hi = (((win.1 / st.dt) + 1e-9).floor() as usize).min(st.n_steps);
        if hi < lo + 1 {
            return Err(Tg1dError::input(
                label,
                format!(
                    "t_window ({:e}, {:e}) holds fewer than two steps of dt = {:e} -- widen it",
                    win.0, win.1, st.dt
                ),
            ));
        }
        self.sites.push(Site {
            v,
            set: self.set,
            z,
            e,
            s: f,
            lo,
            hi,
            dt: st.dt,
            span: (hi - lo) as f64 * st.dt,
            kind,
            law: [(st.a0[e], st.b0[e]), (st.a0[e + 1], st.b0[e + 1])],
            beta1: st.sc.beta1,
            pext: st.pext,
            m: 0.0,
            acc: 0.0,
            value: 0.0,
            lse: 0.0,
            bar: 0.0,
        });
        Ok(self.sites.len() - 1)
    }

    fn value_term(&mut self, site: usize, d: f64, w: f64, quantity: Quantity) {
        self.terms.push(Term::Value {
            site,
            d,
            w2: w * w,
            quantity,
        });
        self.denom += w * w * d * d;
    }

    fn bind(&mut self, s: &NetSetup, v: usize, k: usize, item: &Clinical) -> Result<()> {
        let label = item.label(k);
        let measured = |d: f64, w: f64| d.is_finite() && w > 0.0;
        match item {
            Clinical::Cuff(c) => {
                // the places are checked even when nothing is measured
                let hi = self.site(s, v, &label, c.z, c.window, Kind::Soft(c.sharpness))?;
                let lo = self.site(s, v, &label, c.z, c.window, Kind::Soft(-c.sharpness))?;
                if measured(c.systolic, c.weight_systolic) {
                    self.value_term(hi, c.systolic, c.weight_systolic, Quantity::Systolic);
                }
                if measured(c.diastolic, c.weight_diastolic) {
                    self.value_term(lo, c.diastolic, c.weight_diastolic, Quantity::Diastolic);
                }
            }
            Clinical::MeanFlow(m) => {
                let site = self.site(s, v, &label, m.z, m.window, Kind::Flow)?;
                if measured(m.value, m.weight) {
                    self.value_term(site, m.value, m.weight, Quantity::MeanFlow);
                }
            }
            Clinical::FlowSplit(f) => {
                let rv = match &f.reference_vessel {
                    None => v,
                    Some(name) => s.names.iter().position(|n| n == name).ok_or_else(|| {
                        Tg1dError::input(
                            &label,
                            format!("reference_vessel '{name}' is no vessel of the network"),
                        )
                    })?,
                };
                let num = self.site(s, v, &label, f.z, f.window, Kind::Flow)?;
                let rlabel = if rv == v {
                    format!("{label}, its reference site")
                } else {
                    format!("{label}, its reference site in vessel '{}'", s.names[rv])
                };
                let den = self.site(s, rv, &rlabel, f.reference_z, f.window, Kind::Flow)?;
                if measured(f.fraction, f.weight) {
                    let w2 = f.weight * f.weight;
                    self.terms.push(Term::Ratio {
                        num,
                        den,
                        d: f.fraction,
                        w2,
                        label: label.clone(),
                    });
                    self.denom += w2 * f.fraction * f.fraction;
                }
            }
        }
        Ok(())
    }

    /// Forget the accumulated integrals.
    pub fn reset(&mut self) {
        for st in &mut self.sites {
            st.m = 0.0;
            st.acc = 0.0;
        }
    }

    /// Does step n fall in a window?
    pub fn touches(&self, n: usize) -> bool {
        self.sites.iter().any(|st| n >= st.lo && n <= st.hi)
    }

    /// Does some site measure pressure (the backward sweep then needs the final areas)?
    pub fn has_pressure(&self) -> bool {
        self.sites.iter().any(|st| matches!(st.kind, Kind::Soft(_)))
    }

    /// Add the contributions of the network state `u` at step n.
    pub fn accumulate(&mut self, s: &NetSetup, n: usize, u: &[f64]) {
        for st in &mut self.sites {
            let w = st.w(n);
            if w == 0.0 {
                continue;
            }
            let (a, q) = s.parts(st.v, u);
            let x = st.sample(a, q);
            match st.kind {
                Kind::Flow => st.acc += w * x,
                Kind::Soft(k) => {
                    lse_push(&mut st.m, &mut st.acc, None, k * x, w);
                }
            }
        }
    }

    /// The site values, the terms, their residuals and the sites' adjoint seeds, once every
    /// step is accumulated: `(sum w^2 (f - d)^2, sum w^2 d^2)`. An error names a flow split
    /// whose reference mean flow is 0.
    pub(crate) fn finish(&mut self) -> Result<(f64, f64)> {
        for st in &mut self.sites {
            match st.kind {
                Kind::Flow => st.value = st.acc / st.span,
                Kind::Soft(k) => {
                    st.lse = st.m + st.acc.ln();
                    st.value = (st.lse - st.span.ln()) / k;
                }
            }
            st.bar = 0.0;
        }
        let mut num = 0.0;
        for (i, t) in self.terms.iter().enumerate() {
            match t {
                Term::Value { site, d, w2, .. } => {
                    let f = self.sites[*site].value;
                    let r = w2 * (f - d);
                    self.sites[*site].bar += r;
                    self.res[i] = r;
                    self.values[i] = f;
                    num += w2 * (f - d) * (f - d);
                }
                Term::Ratio {
                    num: a,
                    den: b,
                    d,
                    w2,
                    label,
                } => {
                    let (qa, qb) = (self.sites[*a].value, self.sites[*b].value);
                    if qb == 0.0 || !qb.is_finite() {
                        return Err(Tg1dError::input(
                            label.as_str(),
                            format!("the reference site's mean flow is {qb} -- a flow split needs a nonzero reference flow"),
                        ));
                    }
                    let f = qa / qb;
                    let r = w2 * (f - d);
                    self.sites[*a].bar += r / qb;
                    self.sites[*b].bar -= r * f / qb;
                    self.res[i] = r;
                    self.values[i] = f;
                    num += w2 * (f - d) * (f - d);
                }
            }
        }
        Ok((num, self.denom))
    }

    /// The model value of every measured term after `finish`, in the order of the items
    /// (systolic before diastolic).
    pub fn model_values(&self) -> &[f64] {
        &self.values
    }

    /// Add `dJ/dU^n` (and the wall-law inputs' part of the pressure sites) for every site of
    /// vessel `v` at step n; `a` is that vessel's area at step n.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn add_source(
        &self,
        v: usize,
        n: usize,
        a: &[f64],
        abar: &mut [f64],
        qbar: &mut [f64],
        a0bar: &mut [f64],
        b0bar: &mut [f64],
        b1bar: &mut f64,
    ) {
        for st in self.sites.iter().filter(|st| st.v == v) {
            let w = st.w(n);
            if w == 0.0 || st.bar == 0.0 {
                continue;
            }
            let (e, s) = (st.e, st.s);
            match st.kind {
                Kind::Flow => {
                    let g = st.bar * w / st.span;
                    qbar[e] += (1.0 - s) * g;
                    qbar[e + 1] += s * g;
                }
                Kind::Soft(k) => {
                    let p = st.sample(a, &[]);
                    let g = st.bar * w * (k * p - st.lse).exp();
                    for (j, wi) in [(0, 1.0 - s), (1, s)] {
                        if wi != 0.0 {
                            let i = e + j;
                            let d = st.node_pressure_grad(j, a[i]);
                            abar[i] += wi * g * d[0];
                            a0bar[e + j] += wi * g * d[1];
                            b0bar[e + j] += wi * g * d[2];
                            *b1bar += wi * g * d[3];
                        }
                    }
                }
            }
        }
    }

    /// Per-site tangent accumulators (three numbers a site) for [`ClinicalOp::accumulate_tangent`].
    pub fn tangent_buffer(&self) -> Vec<f64> {
        vec![0.0; 3 * self.sites.len()]
    }

    /// Accumulate the tangents of the window integrals at step n: `u`, `du` the network state
    /// and its tangent, `dpar(v)` vessel v's wall-law input tangents `(A0, beta0, beta1)`.
    pub fn accumulate_tangent<'a>(
        &self,
        s: &NetSetup,
        n: usize,
        u: &[f64],
        du: &[f64],
        dpar: impl Fn(usize) -> (&'a [f64], &'a [f64], f64),
        buf: &mut [f64],
    ) {
        for (st, b) in self.sites.iter().zip(buf.chunks_mut(3)) {
            let w = st.w(n);
            if w == 0.0 {
                continue;
            }
            let (a, q) = s.parts(st.v, u);
            let (da, dq) = s.parts(st.v, du);
            let dx = st.sample_tangent(a, da, dq, dpar(st.v));
            match st.kind {
                Kind::Flow => b[2] += w * dx,
                Kind::Soft(k) => {
                    let x = k * st.sample(a, q);
                    let (m, rest) = b.split_at_mut(1);
                    let (acc, t) = rest.split_at_mut(1);
                    let e = lse_push(&mut m[0], &mut acc[0], Some(&mut t[0]), x, w);
                    // d(value) = sum w_n exp(k P_n - L) dP_n: the same scale as acc
                    t[0] += w * e * dx;
                }
            }
        }
    }

    /// The tangent of every term's model value (after `finish`), in the order of
    /// [`ClinicalOp::rows`].
    pub fn term_tangents(&self, buf: &[f64]) -> Vec<f64> {
        let dval = |i: usize| {
            let st = &self.sites[i];
            let b = &buf[3 * i..3 * i + 3];
            match st.kind {
                Kind::Flow => b[2] / st.span,
                Kind::Soft(_) => b[2] / b[1],
            }
        };
        self.terms
            .iter()
            .map(|t| match t {
                Term::Value { site, .. } => dval(*site),
                Term::Ratio { num, den, .. } => {
                    let qb = self.sites[*den].value;
                    let f = self.sites[*num].value / qb;
                    (dval(*num) - f * dval(*den)) / qb
                }
            })
            .collect()
    }

    /// What each term (one measured clinical value) is, in the order of the misfit's terms:
    /// the rows clinical data add to the Gauss–Newton matrix ([`crate::identify`]).
    pub fn rows(&self) -> Vec<ClinicalRow> {
        self.terms
            .iter()
            .map(|t| {
                let (site, w2, quantity, datum) = match t {
                    Term::Value {
                        site,
                        w2,
                        quantity,
                        d,
                    } => (*site, *w2, *quantity, *d),
                    Term::Ratio { num, w2, d, .. } => (*num, *w2, Quantity::FlowSplit, *d),
                };
                let st = &self.sites[site];
                ClinicalRow {
                    vessel: st.v,
                    set: st.set,
                    z: st.z,
                    quantity,
                    weight: w2.sqrt(),
                    datum,
                }
            })
            .collect()
    }

    /// dJ from the tangents of the window integrals (after `finish`): each term's residual
    /// times its value's tangent ([`ClinicalOp::term_tangents`]), summed in term order.
    pub fn tangent_cost(&self, buf: &[f64]) -> f64 {
        let mut dj = 0.0;
        for (r, dv) in self.res.iter().zip(self.term_tangents(buf)) {
            dj += r * dv;
        }
        dj
    }
}
