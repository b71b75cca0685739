//! Parameterizations `theta -> model inputs` and the transpose of their Jacobian (docs/model.md §6).
//!
//! Each parameter is named like the constructor argument it replaces; its derivative holds
//! the other arguments fixed (a vessel built with `beta` keeps `beta0 = 2 rho A0 beta` tied to
//! `area0`).

use crate::adjoint::InputVector;
use crate::error::{Result, Tg1dError};
use crate::forward::Side;
use crate::model::{Condition, Problem, Vessel};
use crate::network::{NetProblem, Network};
use serde::{Deserialize, Serialize};

/// A model input that can be estimated or differentiated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Param {
    /// the paper's scalar beta (vessels built with `beta`)
    Beta,
    /// wall coefficient per node (vessels built with `beta0`)
    Beta0,
    /// rest area per node
    Area0,
    /// wall-law power (vessels built with `beta0`)
    Beta1,
    /// Coriolis coefficient
    Alpha,
    /// friction Kr
    Friction,
    /// samples of the inlet condition
    Inlet,
    /// samples of the outlet condition
    Outlet,
    /// Windkessel proximal resistance
    R1,
    /// Windkessel compliance
    C,
    /// Windkessel distal resistance
    R2,
    /// reflection coefficient of a reflection outlet
    Rt,
    /// Kelvin–Voigt wall coefficient `Gamma` per node (visco-elastic vessels, docs/model.md §14)
    #[serde(rename = "wall_viscosity")]
    WallViscosity,
}

/// Every parameter name, in the order used in messages.
pub const PARAM_NAMES: [&str; 13] = [
    "beta",
    "beta0",
    "area0",
    "beta1",
    "alpha",
    "friction",
    "inlet",
    "outlet",
    "r1",
    "c",
    "r2",
    "rt",
    "wall_viscosity",
];

/// One vessel's inputs as the parameterizations see them: the vessel, the conditions at its
/// ends (`None`: a junction), and whether its initial state is the rest state (tied to `A0`).
#[derive(Clone, Copy, Debug)]
pub struct VesselParts<'a> {
    /// the vessel
    pub vessel: &'a Vessel,
    /// condition at z = 0 (None: a junction)
    pub inlet: Option<&'a Condition>,
    /// condition at z = L (None: a junction)
    pub outlet: Option<&'a Condition>,
    /// the initial state is the rest state `A^0 = A0`
    pub rest_initial: bool,
}

/// [`VesselParts`], mutable (what [`Param::set_parts`] changes).
#[derive(Debug)]
pub struct VesselPartsMut<'a> {
    /// the vessel
    pub vessel: &'a mut Vessel,
    /// condition at z = 0 (None: a junction)
    pub inlet: Option<&'a mut Condition>,
    /// condition at z = L (None: a junction)
    pub outlet: Option<&'a mut Condition>,
}

impl<'a> VesselParts<'a> {
    /// The one vessel of a single-vessel problem.
    pub fn of(problem: &'a Problem) -> VesselParts<'a> {
        VesselParts {
            vessel: &problem.vessel,
            inlet: Some(&problem.inlet),
            outlet: Some(&problem.outlet),
            rest_initial: problem.initial_area.is_none(),
        }
    }
}

fn kind_of(c: Option<&Condition>) -> &'static str {
    c.map_or("a junction", |c| c.kind())
}

impl Param {
    /// Parse a name (`"beta"`, `"beta0"`, `"area0"`, `"beta1"`, `"alpha"`, `"friction"`,
    /// `"inlet"`, `"outlet"`).
    pub fn parse(name: &str) -> Result<Param> {
        Ok(match name {
            "beta" => Param::Beta,
            "beta0" => Param::Beta0,
            "area0" => Param::Area0,
            "beta1" => Param::Beta1,
            "alpha" => Param::Alpha,
            "friction" => Param::Friction,
            "inlet" => Param::Inlet,
            "outlet" => Param::Outlet,
            "r1" => Param::R1,
            "c" => Param::C,
            "r2" => Param::R2,
            "rt" => Param::Rt,
            "wall_viscosity" => Param::WallViscosity,
            _ => {
                return Err(Tg1dError::input(
                    "parameter name",
                    format!(
                        "unknown parameter {name:?}; known names: {}",
                        PARAM_NAMES.join(", ")
                    ),
                ))
            }
        })
    }

    /// The name.
    pub fn name(self) -> &'static str {
        PARAM_NAMES[self as usize]
    }

    /// Is it a nodal field?
    pub fn is_field(self) -> bool {
        matches!(self, Param::Beta0 | Param::Area0 | Param::WallViscosity)
    }

    /// Check that `problem` has this parameter, and return its length.
    pub fn size(self, problem: &Problem) -> Result<usize> {
        self.size_parts(&VesselParts::of(problem))
    }

    /// [`Param::size`] for one vessel's inputs.
    pub fn size_parts(self, p: &VesselParts) -> Result<usize> {
        let v = p.vessel;
        let n = v.mesh.n_nodes();
        match self {
            Param::Beta => {
                if v.beta.is_none() {
                    return Err(Tg1dError::input(
                        "beta",
                        "the vessel was built with beta0, not beta -- ask for \"beta0\" (per node), or build the vessel with beta=...",
                    ));
                }
                Ok(1)
            }
            Param::Beta0 => {
                if v.beta.is_some() {
                    return Err(Tg1dError::input(
                        "beta0",
                        "the vessel was built with beta (beta0 = 2 rho A0 beta is tied to area0) -- ask for \"beta\", or build the vessel with beta0=...",
                    ));
                }
                Ok(n)
            }
            Param::Beta1 => {
                if v.beta.is_some() {
                    return Err(Tg1dError::input(
                        "beta1",
                        "the vessel was built with beta, which fixes beta1 = 1/2 -- build it with beta0=... to vary beta1",
                    ));
                }
                Ok(1)
            }
            Param::Area0 => Ok(n),
            Param::WallViscosity => {
                if !v.is_viscous() {
                    return Err(Tg1dError::input(
                        "wall_viscosity",
                        "the vessel's wall is elastic (no Kelvin–Voigt coefficient) -- build it with wall_viscosity=... (0 is allowed) to estimate the coefficient",
                    ));
                }
                Ok(n)
            }
            Param::Alpha | Param::Friction => Ok(1),
            Param::R1 | Param::C | Param::R2 => match p.outlet {
                Some(Condition::Windkessel(_)) => Ok(1),
                c => Err(Tg1dError::input(
                    self.name(),
                    format!("the outlet is {}, not a Windkessel -- r1, c, r2 exist for a Windkessel outlet", kind_of(c)),
                )),
            },
            Param::Rt => match p.outlet {
                Some(Condition::Reflection(_)) => Ok(1),
                c => Err(Tg1dError::input(
                    "rt",
                    format!("the outlet is {}, not a reflection -- rt exists for a reflection outlet", kind_of(c)),
                )),
            },
            Param::Inlet | Param::Outlet => {
                let c = if self == Param::Inlet { p.inlet } else { p.outlet };
                c.and_then(|c| c.series()).map(|s| s.v.len()).ok_or_else(|| {
                    Tg1dError::input(self.name(), format!("the {} condition is {} and has no data to estimate", self.name(), kind_of(c)))
                })
            }
        }
    }

    /// Current values in `problem`.
    pub fn get(self, problem: &Problem) -> Result<Vec<f64>> {
        self.get_parts(&VesselParts::of(problem))
    }

    /// [`Param::get`] for one vessel's inputs.
    pub fn get_parts(self, p: &VesselParts) -> Result<Vec<f64>> {
        self.size_parts(p)?;
        let v = p.vessel;
        let series = |c: Option<&Condition>| {
            c.and_then(|c| c.series())
                .map(|s| s.v.clone())
                .unwrap_or_default()
        };
        Ok(match self {
            Param::Beta => vec![v.beta.unwrap_or(f64::NAN)],
            Param::Beta0 => v.beta0.clone(),
            Param::Area0 => v.a0.clone(),
            Param::WallViscosity => v.wall_viscosity.clone(),
            Param::Beta1 => vec![v.beta1],
            Param::Alpha => vec![v.alpha],
            Param::Friction => vec![v.kr],
            Param::Inlet => series(p.inlet),
            Param::Outlet => series(p.outlet),
            Param::R1 | Param::C | Param::R2 => match p.outlet {
                Some(Condition::Windkessel(w)) => vec![match self {
                    Param::R1 => w.r1,
                    Param::C => w.c,
                    _ => w.r2,
                }],
                _ => Vec::new(),
            },
            Param::Rt => match p.outlet {
                Some(Condition::Reflection(rt)) => vec![*rt],
                _ => Vec::new(),
            },
        })
    }

    /// Set the values in `problem` (validated: a value out of the model's domain is an error).
    pub fn set(self, problem: &mut Problem, x: &[f64]) -> Result<()> {
        let Problem {
            vessel,
            inlet,
            outlet,
            ..
        } = problem;
        self.set_parts(
            VesselPartsMut {
                vessel,
                inlet: Some(inlet),
                outlet: Some(outlet),
            },
            x,
        )
    }

    /// [`Param::set`] for one vessel's inputs.
    pub fn set_parts(self, p: VesselPartsMut, x: &[f64]) -> Result<()> {
        let n = self.size_parts(&VesselParts {
            vessel: p.vessel,
            inlet: p.inlet.as_deref(),
            outlet: p.outlet.as_deref(),
            rest_initial: false,
        })?;
        if x.len() != n {
            return Err(Tg1dError::input(
                self.name(),
                format!("has {} values, expected {n}", x.len()),
            ));
        }
        let pos = |name: &str, v: f64| -> Result<()> {
            if !(v > 0.0) || !v.is_finite() {
                return Err(Tg1dError::input(
                    name,
                    format!("must be finite and > 0 (got {v})"),
                ));
            }
            Ok(())
        };
        let v = p.vessel;
        match self {
            Param::Beta => {
                pos("beta", x[0])?;
                let b0 = Vessel::beta0_from_beta(&v.a0, v.rho, x[0]);
                if let Some(i) = b0.iter().position(|b| !(b.is_finite() && *b > 0.0)) {
                    return Err(Tg1dError::input(
                        "beta",
                        format!("beta0 = 2 rho A0 beta = {:e} at node {i} is out of range (beta = {:e}) -- check the units", b0[i], x[0]),
                    ));
                }
                v.beta = Some(x[0]);
                v.beta0 = b0;
            }
            Param::Beta0 => {
                if let Some(i) = x.iter().position(|b| !(*b > 0.0) || !b.is_finite()) {
                    return Err(Tg1dError::input(
                        "beta0",
                        format!("must be finite and > 0; node {i} has {}", x[i]),
                    ));
                }
                v.beta0 = x.to_vec();
            }
            Param::Area0 => v.set_area0(x.to_vec())?,
            Param::WallViscosity => {
                if let Some(i) = x.iter().position(|g| !(*g >= 0.0) || !g.is_finite()) {
                    return Err(Tg1dError::input(
                        "wall_viscosity",
                        format!("must be finite and >= 0; node {i} has {}", x[i]),
                    ));
                }
                v.wall_viscosity = x.to_vec();
            }
            Param::Beta1 => {
                pos("beta1", x[0])?;
                v.beta1 = x[0];
            }
            Param::Alpha => {
                pos("alpha", x[0])?;
                v.alpha = x[0];
            }
            Param::Friction => {
                if !(x[0] >= 0.0) || !x[0].is_finite() {
                    return Err(Tg1dError::input(
                        "friction",
                        format!("must be finite and >= 0 (got {})", x[0]),
                    ));
                }
                v.kr = x[0];
            }
            Param::Inlet | Param::Outlet => {
                if let Some(i) = x.iter().position(|b| !b.is_finite()) {
                    return Err(Tg1dError::input(
                        self.name(),
                        format!("sample {i} is {}", x[i]),
                    ));
                }
                let c = if self == Param::Inlet {
                    p.inlet
                } else {
                    p.outlet
                };
                if let Some(Condition::Flux(s) | Condition::Pressure(s) | Condition::Area(s)) = c {
                    s.v.copy_from_slice(x);
                }
            }
            Param::R1 | Param::C | Param::R2 => {
                if let Some(Condition::Windkessel(w)) = p.outlet {
                    let mut nw = *w;
                    match self {
                        Param::R1 => nw.r1 = x[0],
                        Param::C => nw.c = x[0],
                        _ => nw.r2 = x[0],
                    }
                    *w = crate::model::Windkessel::new(nw.r1, nw.c, nw.r2, nw.p_out)?;
                }
            }
            Param::Rt => {
                if !(x[0].abs() <= 1.0) {
                    return Err(Tg1dError::input(
                        "rt",
                        format!("must be in [-1, 1] (got {})", x[0]),
                    ));
                }
                if let Some(Condition::Reflection(rt)) = p.outlet {
                    *rt = x[0];
                }
            }
        }
        Ok(())
    }

    /// dJ/d(this parameter) from the gradient over every input, holding the other
    /// constructor arguments fixed.
    pub fn pullback(self, problem: &Problem, g: &InputVector) -> Result<Vec<f64>> {
        self.pullback_parts(&VesselParts::of(problem), g)
    }

    /// [`Param::pullback`] for one vessel's inputs and gradient.
    pub fn pullback_parts(self, p: &VesselParts, g: &InputVector) -> Result<Vec<f64>> {
        self.size_parts(p)?;
        let v = p.vessel;
        Ok(match self {
            Param::Beta => vec![g
                .beta0
                .iter()
                .zip(&v.a0)
                .map(|(gb, a)| gb * 2.0 * v.rho * a)
                .sum()],
            Param::Beta0 => g.beta0.clone(),
            Param::Area0 => {
                let mut ga = match v.beta {
                    Some(beta) => {
                        g.a0.iter()
                            .zip(&g.beta0)
                            .map(|(ga, gb)| ga + gb * 2.0 * v.rho * beta)
                            .collect()
                    }
                    None => g.a0.clone(),
                };
                // the default initial state is the rest state A^0 = A0: tied to area0 too
                if p.rest_initial {
                    for (a, b) in ga.iter_mut().zip(&g.initial_area) {
                        *a += b;
                    }
                }
                ga
            }
            Param::WallViscosity => g.wall_viscosity.clone(),
            Param::Beta1 => vec![g.beta1],
            Param::Alpha => vec![g.alpha],
            Param::Friction => vec![g.kr],
            Param::Inlet => g.inlet.clone(),
            Param::Outlet => g.outlet.clone(),
            Param::R1 => vec![g.windkessel[0]],
            Param::C => vec![g.windkessel[1]],
            Param::R2 => vec![g.windkessel[2]],
            Param::Rt => vec![g.rt[1]],
        })
    }

    /// Component `i` of this parameter as a direction in one vessel's inputs, added to `d`
    /// (a column of the Jacobian of `theta -> inputs`, the counterpart of the pullback).
    pub fn pushforward_parts(self, p: &VesselParts, i: usize, d: &mut InputVector) {
        let v = p.vessel;
        match self {
            Param::Beta => {
                for (k, a) in v.a0.iter().enumerate() {
                    d.beta0[k] = 2.0 * v.rho * a;
                }
            }
            Param::Beta0 => d.beta0[i] = 1.0,
            Param::Area0 => {
                d.a0[i] = 1.0;
                if let Some(beta) = v.beta {
                    d.beta0[i] = 2.0 * v.rho * beta;
                }
                if p.rest_initial {
                    d.initial_area[i] = 1.0;
                }
            }
            Param::Beta1 => d.beta1 = 1.0,
            Param::Alpha => d.alpha = 1.0,
            Param::Friction => d.kr = 1.0,
            Param::Inlet => d.inlet[i] = 1.0,
            Param::Outlet => d.outlet[i] = 1.0,
            Param::R1 => d.windkessel[0] = 1.0,
            Param::C => d.windkessel[1] = 1.0,
            Param::R2 => d.windkessel[2] = 1.0,
            Param::Rt => d.rt[1] = 1.0,
            Param::WallViscosity => d.wall_viscosity[i] = 1.0,
        }
    }
}

/// An ordered set of parameters: the vector `theta` is their concatenation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ParamSet {
    /// the parameters, in order
    pub params: Vec<Param>,
    /// their lengths
    pub sizes: Vec<usize>,
}

impl ParamSet {
    /// Check every name against `problem`; no duplicates.
    pub fn new(problem: &Problem, params: &[Param]) -> Result<ParamSet> {
        let mut sizes = Vec::with_capacity(params.len());
        for (k, p) in params.iter().enumerate() {
            if params[..k].contains(p) {
                return Err(Tg1dError::input(
                    "parameters",
                    format!("{:?} is named twice", p.name()),
                ));
            }
            sizes.push(p.size(problem)?);
        }
        if params.is_empty() {
            return Err(Tg1dError::input(
                "parameters",
                "name at least one parameter",
            ));
        }
        Ok(ParamSet {
            params: params.to_vec(),
            sizes,
        })
    }

    /// Length of theta.
    pub fn len(&self) -> usize {
        self.sizes.iter().sum()
    }

    /// Is the set empty (never, once built)?
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// theta of `problem`.
    pub fn get(&self, problem: &Problem) -> Result<Vec<f64>> {
        let mut x = Vec::with_capacity(self.len());
        for p in &self.params {
            x.extend(p.get(problem)?);
        }
        Ok(x)
    }

    /// A copy of `base` carrying `theta`.
    pub fn apply(&self, base: &Problem, theta: &[f64]) -> Result<Problem> {
        if theta.len() != self.len() {
            return Err(Tg1dError::input(
                "theta",
                format!("has {} values, expected {}", theta.len(), self.len()),
            ));
        }
        let mut p = base.clone();
        let mut off = 0;
        for (par, &n) in self.params.iter().zip(&self.sizes) {
            par.set(&mut p, &theta[off..off + n])?;
            off += n;
        }
        Ok(p)
    }

    /// dJ/dtheta from the gradient over every input.
    pub fn pullback(&self, problem: &Problem, g: &InputVector) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.len());
        for p in &self.params {
            out.extend(p.pullback(problem, g)?);
        }
        Ok(out)
    }

    /// The direction in the space of all model inputs of component `j` of theta: the column of
    /// the Jacobian of `theta -> inputs` (the tangent counterpart of [`ParamSet::pullback`]).
    pub fn pushforward(&self, problem: &Problem, j: usize) -> Result<InputVector> {
        let mut d = InputVector::zeros_for(problem);
        let mut off = 0;
        for (p, &n) in self.params.iter().zip(&self.sizes) {
            if j < off + n {
                p.pushforward_parts(&VesselParts::of(problem), j - off, &mut d);
                return Ok(d);
            }
            off += n;
        }
        Err(Tg1dError::input(
            "theta component",
            format!("{j} is out of range (theta has {} components)", self.len()),
        ))
    }

    /// The (offset, length) of parameter k in theta.
    pub fn range(&self, k: usize) -> (usize, usize) {
        (self.sizes[..k].iter().sum(), self.sizes[k])
    }
}

/// A parameter of a network problem (docs/model.md §9).
///
/// - [`NetParam::Vessel`]: one vessel's input, named `"<vessel>.<name>"` (`"aorta.beta0"`,
///   `"iliac_L.r2"`, `"aorta.inlet"`), with the single-vessel meaning of `<name>`.
/// - [`NetParam::Factor`]: one scalar `s` shared by several inputs, each scaled from its value
///   in the problem the set was built on, `x_m = s x_m^base` (one stiffness factor for a group
///   of segments, one factor on every peripheral resistance). `s = 1` is the base problem; its
///   gradient is `sum_m <x_m^base, dJ/dx_m>`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum NetParam {
    /// one vessel's input
    Vessel {
        /// vessel index
        vessel: usize,
        /// the input
        param: Param,
    },
    /// a factor shared by several inputs
    Factor {
        /// its name
        label: String,
        /// the inputs it scales: (vessel, input)
        members: Vec<(usize, Param)>,
    },
}

/// The vessel parts of vessel v of a network problem.
fn net_parts(problem: &NetProblem, v: usize) -> VesselParts<'_> {
    let net = &problem.network;
    VesselParts {
        vessel: net.vessel(v),
        inlet: net.condition(v, Side::Inlet),
        outlet: net.condition(v, Side::Outlet),
        rest_initial: problem.initial.is_none(),
    }
}

/// An error of parameter `param` of vessel `vessel`, named `"<vessel>.<name>"`.
fn named(e: Tg1dError, vessel: &str) -> Tg1dError {
    match e {
        Tg1dError::Input { name, reason } => Tg1dError::Input {
            name: format!("{vessel}.{name}"),
            reason,
        },
        e => e,
    }
}

impl NetParam {
    /// Parse `"<vessel>.<name>"` against the network (the last `.` separates the name), or a
    /// factor written `"<label>=<vessel>.<name>+<vessel>.<name>+..."` (what [`NetParam::name`]
    /// gives back: `"stiffness=c1.beta0+c2.beta0"`).
    pub fn parse(net: &Network, name: &str) -> Result<NetParam> {
        if let Some((label, members)) = name.split_once('=') {
            let label = label.trim();
            if label.is_empty() {
                return Err(Tg1dError::input(
                    "parameter name",
                    format!("{name:?}: a factor is written \"<label>=<vessel>.<name>+...\" with a label before the '='"),
                ));
            }
            let members: Vec<&str> = members.split('+').map(str::trim).collect();
            return NetParam::factor(net, label, &members);
        }
        let (vname, pname) = name.rsplit_once('.').ok_or_else(|| {
            Tg1dError::input(
                "parameter name",
                format!("{name:?}: a network parameter is named \"<vessel>.<name>\" (e.g. \"{}.beta0\")", net.name(0)),
            )
        })?;
        let vessel = net.index(vname).ok_or_else(|| {
            Tg1dError::input(
                "parameter name",
                format!("{name:?}: '{vname}' is no vessel of the network"),
            )
        })?;
        let param = Param::parse(pname).map_err(|e| named(e, vname))?;
        Ok(NetParam::Vessel { vessel, param })
    }

    /// A factor named `label` over the inputs named `"<vessel>.<name>"`.
    pub fn factor(net: &Network, label: &str, members: &[&str]) -> Result<NetParam> {
        if members.is_empty() {
            return Err(Tg1dError::input(
                format!("factor {label:?}"),
                "scales no input -- name at least one \"<vessel>.<name>\"",
            ));
        }
        if label.contains(['=', '+']) {
            return Err(Tg1dError::input(
                format!("factor {label:?}"),
                "its label contains '=' or '+' -- give a label without them",
            ));
        }
        let members = members
            .iter()
            .map(|m| match NetParam::parse(net, m)? {
                NetParam::Vessel { vessel, param } => Ok((vessel, param)),
                NetParam::Factor { .. } => Err(Tg1dError::input(
                    format!("factor {label:?}"),
                    format!("member {m:?} is itself a factor -- members are \"<vessel>.<name>\""),
                )),
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(NetParam::Factor {
            label: label.to_string(),
            members,
        })
    }

    /// Its name, which [`NetParam::parse`] reads back: `"<vessel>.<name>"`, or for a factor
    /// `"<label>=<member>+<member>+..."`.
    pub fn name(&self, net: &Network) -> String {
        match self {
            NetParam::Vessel { vessel, param } => format!("{}.{}", net.name(*vessel), param.name()),
            NetParam::Factor { label, members } => {
                let m: Vec<String> = members
                    .iter()
                    .map(|(v, q)| format!("{}.{}", net.name(*v), q.name()))
                    .collect();
                format!("{label}={}", m.join("+"))
            }
        }
    }

    /// The factor's label, or the name of a vessel parameter.
    pub fn label(&self, net: &Network) -> String {
        match self {
            NetParam::Factor { label, .. } => label.clone(),
            v => v.name(net),
        }
    }

    fn inputs(&self) -> Vec<(usize, Param)> {
        match self {
            NetParam::Vessel { vessel, param } => vec![(*vessel, *param)],
            NetParam::Factor { members, .. } => members.clone(),
        }
    }
}

/// An ordered set of network parameters: `theta` is their concatenation (a factor is one
/// component).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetParamSet {
    /// the parameters, in order
    pub params: Vec<NetParam>,
    /// their lengths
    pub sizes: Vec<usize>,
    /// per parameter, per member: the base values of a factor's inputs (empty for the others)
    bases: Vec<Vec<Vec<f64>>>,
}

impl NetParamSet {
    /// Per vessel of a network of `n_vessels`: whether some parameter of the set is (or scales)
    /// its `beta1`, so that the gradient needs that vessel's `beta1` adjoint.
    pub fn beta1_vessels(&self, n_vessels: usize) -> Vec<bool> {
        let mut w = vec![false; n_vessels];
        for p in &self.params {
            match p {
                NetParam::Vessel {
                    vessel,
                    param: Param::Beta1,
                } => w[*vessel] = true,
                NetParam::Factor { members, .. } => {
                    for (v, q) in members {
                        if *q == Param::Beta1 {
                            w[*v] = true;
                        }
                    }
                }
                _ => {}
            }
        }
        w
    }

    /// Check every parameter against `problem`; no input named twice (directly or by a factor).
    pub fn new(problem: &NetProblem, params: &[NetParam]) -> Result<NetParamSet> {
        if params.is_empty() {
            return Err(Tg1dError::input(
                "parameters",
                "name at least one parameter",
            ));
        }
        let net = &problem.network;
        let mut seen: Vec<(usize, Param)> = Vec::new();
        let (mut sizes, mut bases) = (Vec::new(), Vec::new());
        for p in params {
            let mut base = Vec::new();
            for (v, par) in p.inputs() {
                let parts = net_parts(problem, v);
                let n = par.size_parts(&parts).map_err(|e| named(e, net.name(v)))?;
                if seen.contains(&(v, par)) {
                    return Err(Tg1dError::input(
                        "parameters",
                        format!(
                            "{}.{} is named twice (directly or through a factor)",
                            net.name(v),
                            par.name()
                        ),
                    ));
                }
                seen.push((v, par));
                match p {
                    NetParam::Vessel { .. } => sizes.push(n),
                    NetParam::Factor { .. } => base.push(par.get_parts(&parts)?),
                }
            }
            if let NetParam::Factor { label, .. } = p {
                if base.iter().all(|b| b.iter().all(|x| *x == 0.0)) {
                    return Err(Tg1dError::input(
                        format!("factor {label:?}"),
                        "scales inputs that are all zero: the factor would change nothing",
                    ));
                }
                sizes.push(1);
            }
            bases.push(base);
        }
        Ok(NetParamSet {
            params: params.to_vec(),
            sizes,
            bases,
        })
    }

    /// Length of theta.
    pub fn len(&self) -> usize {
        self.sizes.iter().sum()
    }

    /// Is the set empty (never, once built)?
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The (offset, length) of parameter k in theta.
    pub fn range(&self, k: usize) -> (usize, usize) {
        (self.sizes[..k].iter().sum(), self.sizes[k])
    }

    /// theta of `problem` (a factor: the ratio of its first nonzero input to its base value).
    pub fn get(&self, problem: &NetProblem) -> Result<Vec<f64>> {
        let mut x = Vec::with_capacity(self.len());
        for (p, base) in self.params.iter().zip(&self.bases) {
            match p {
                NetParam::Vessel { vessel, param } => {
                    x.extend(param.get_parts(&net_parts(problem, *vessel))?)
                }
                NetParam::Factor { members, .. } => {
                    let mut s = f64::NAN;
                    'm: for ((v, par), b) in members.iter().zip(base) {
                        let cur = par.get_parts(&net_parts(problem, *v))?;
                        for (c, b) in cur.iter().zip(b) {
                            if *b != 0.0 {
                                s = c / b;
                                break 'm;
                            }
                        }
                    }
                    x.push(s);
                }
            }
        }
        Ok(x)
    }

    /// A copy of `base` carrying `theta` (every value validated).
    pub fn apply(&self, base: &NetProblem, theta: &[f64]) -> Result<NetProblem> {
        if theta.len() != self.len() {
            return Err(Tg1dError::input(
                "theta",
                format!("has {} values, expected {}", theta.len(), self.len()),
            ));
        }
        let net = &base.network;
        let mut spec = net.spec().clone();
        let mut off = 0;
        for ((p, &n), b) in self.params.iter().zip(&self.sizes).zip(&self.bases) {
            let x = &theta[off..off + n];
            off += n;
            for (m, (v, par)) in p.inputs().into_iter().enumerate() {
                let values: Vec<f64> = match p {
                    NetParam::Vessel { .. } => x.to_vec(),
                    NetParam::Factor { .. } => b[m].iter().map(|bi| x[0] * bi).collect(),
                };
                let name = net.name(v).to_string();
                let parts = VesselPartsMut {
                    vessel: &mut spec.vessels[v].1,
                    inlet: spec
                        .inlets
                        .iter_mut()
                        .find(|(nm, _)| *nm == name)
                        .map(|(_, c)| c),
                    outlet: spec
                        .outlets
                        .iter_mut()
                        .find(|(nm, _)| *nm == name)
                        .map(|(_, c)| c),
                };
                par.set_parts(parts, &values).map_err(|e| named(e, &name))?;
            }
        }
        let network = Network::try_from(spec)?;
        NetProblem::new(network, base.dt, base.n_steps, base.initial.clone())
    }

    /// dJ/dtheta from the gradient over every input of every vessel.
    pub fn pullback(&self, problem: &NetProblem, g: &[InputVector]) -> Result<Vec<f64>> {
        let mut out = Vec::with_capacity(self.len());
        for (p, b) in self.params.iter().zip(&self.bases) {
            match p {
                NetParam::Vessel { vessel, param } => {
                    out.extend(param.pullback_parts(&net_parts(problem, *vessel), &g[*vessel])?)
                }
                NetParam::Factor { members, .. } => {
                    let mut s = 0.0;
                    for ((v, par), b) in members.iter().zip(b) {
                        let gm = par.pullback_parts(&net_parts(problem, *v), &g[*v])?;
                        s += gm.iter().zip(b).map(|(g, b)| g * b).sum::<f64>();
                    }
                    out.push(s);
                }
            }
        }
        Ok(out)
    }

    /// The direction in the space of every vessel's inputs of component `j` of theta (a column
    /// of the Jacobian of `theta -> inputs`).
    pub fn pushforward(&self, problem: &NetProblem, j: usize) -> Result<Vec<InputVector>> {
        let mut d = InputVector::zeros_for_network(&problem.network);
        let mut off = 0;
        for ((p, &n), b) in self.params.iter().zip(&self.sizes).zip(&self.bases) {
            if j < off + n {
                match p {
                    NetParam::Vessel { vessel, param } => param.pushforward_parts(
                        &net_parts(problem, *vessel),
                        j - off,
                        &mut d[*vessel],
                    ),
                    NetParam::Factor { members, .. } => {
                        for ((v, par), b) in members.iter().zip(b) {
                            let parts = net_parts(problem, *v);
                            let zero =
                                InputVector::zeros_for_network(&problem.network).swap_remove(*v);
                            for (i, bi) in b.iter().enumerate() {
                                let mut col = zero.clone();
                                par.pushforward_parts(&parts, i, &mut col);
                                d[*v].axpy(*bi, &col);
                            }
                        }
                    }
                }
                return Ok(d);
            }
            off += n;
        }
        Err(Tg1dError::input(
            "theta component",
            format!("{j} is out of range (theta has {} components)", self.len()),
        ))
    }

    /// The parameters' names.
    pub fn names(&self, net: &Network) -> Vec<String> {
        self.params.iter().map(|p| p.name(net)).collect()
    }
}
