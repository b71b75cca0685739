//! Networks of vessels joined at junctions (docs/model.md §9): the model a user builds, its
//! validation, and the problem over it. A single vessel is the network of one vessel with a
//! condition at each end ([`NetProblem::from_problem`]); the engine runs every problem as a
//! network.

use crate::error::{Result, Tg1dError};
use crate::forward::Side;
use crate::model::{validate_initial, validate_time, Condition, Problem, Vessel};
use serde::{Deserialize, Serialize};

/// Which pressure is continuous across a junction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum JunctionPressure {
    /// `Pext + psi(A) + rho/2 (Q/A)^2` (the default)
    #[default]
    Total,
    /// `Pext + psi(A)`
    Static,
}

impl JunctionPressure {
    /// Parse `"total"` or `"static"`.
    pub fn parse(s: &str) -> Result<JunctionPressure> {
        match s {
            "total" => Ok(JunctionPressure::Total),
            "static" => Ok(JunctionPressure::Static),
            _ => Err(Tg1dError::input(
                "junction pressure",
                format!("must be \"total\" or \"static\" (got {s:?})"),
            )),
        }
    }

    /// `"total"` / `"static"`.
    pub fn name(self) -> &'static str {
        match self {
            JunctionPressure::Total => "total",
            JunctionPressure::Static => "static",
        }
    }
}

/// A junction: the vessels whose end (z = L) meets it (`parents`) and those whose start
/// (z = 0) meets it (`children`), by name; `k = parents + children >= 2`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Junction {
    /// vessels ending at the junction
    pub parents: Vec<String>,
    /// vessels starting at the junction
    pub children: Vec<String>,
    /// the pressure that is continuous
    #[serde(default)]
    pub pressure: JunctionPressure,
}

impl Junction {
    /// A junction of these parents and children.
    pub fn new(parents: &[&str], children: &[&str], pressure: JunctionPressure) -> Junction {
        Junction {
            parents: parents.iter().map(|s| s.to_string()).collect(),
            children: children.iter().map(|s| s.to_string()).collect(),
            pressure,
        }
    }

    /// "(parents a; children b, c)", for messages.
    pub fn describe(&self) -> String {
        format!(
            "(parents {}; children {})",
            if self.parents.is_empty() {
                "none".to_string()
            } else {
                self.parents.join(", ")
            },
            if self.children.is_empty() {
                "none".to_string()
            } else {
                self.children.join(", ")
            }
        )
    }
}

/// What sits at one end of a vessel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EndAt {
    /// a boundary condition: index into [`Network::conditions`]
    Condition(usize),
    /// a junction: its index
    Junction(usize),
}

/// The user's description of a network, as built or deserialized (see [`Network::new`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkSpec {
    /// vessels, by name, in order
    pub vessels: Vec<(String, Vessel)>,
    /// junctions
    pub junctions: Vec<Junction>,
    /// conditions at the start (z = 0) of vessels that start at no junction
    pub inlets: Vec<(String, Condition)>,
    /// conditions at the end (z = L) of vessels that end at none
    pub outlets: Vec<(String, Condition)>,
}

/// A validated network: named vessels (one density), junctions, and a condition or a
/// junction at every vessel end.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NetworkSpec", into = "NetworkSpec")]
pub struct Network {
    spec: NetworkSpec,
    /// per vessel: what sits at its start and its end
    ends: Vec<[EndAt; 2]>,
    /// every condition: (vessel, side, condition)
    conditions: Vec<(usize, Side, Condition)>,
    /// per junction: (vessel, side) of its ends, parents first, in the order given
    junction_ends: Vec<Vec<(usize, Side)>>,
}

impl TryFrom<NetworkSpec> for Network {
    type Error = Tg1dError;
    fn try_from(s: NetworkSpec) -> Result<Network> {
        Network::from_spec(s)
    }
}

impl From<Network> for NetworkSpec {
    fn from(n: Network) -> NetworkSpec {
        n.spec
    }
}

/// The largest number of vessels in a network.
pub const MAX_VESSELS: usize = 100_000;

/// "start (z = 0)" / "end (z = L)".
pub fn end_name(side: Side) -> &'static str {
    match side {
        Side::Inlet => "start (z = 0)",
        Side::Outlet => "end (z = L)",
    }
}

impl Network {
    /// Build and validate a network: every vessel end has exactly one condition or one
    /// junction, junctions name vessels and have at least two ends, every vessel is connected
    /// to a boundary condition, and all vessels have one density.
    pub fn new(
        vessels: Vec<(String, Vessel)>,
        junctions: Vec<Junction>,
        inlets: Vec<(String, Condition)>,
        outlets: Vec<(String, Condition)>,
    ) -> Result<Network> {
        Network::from_spec(NetworkSpec {
            vessels,
            junctions,
            inlets,
            outlets,
        })
    }

    /// The network of one vessel, named `name`, with a condition at each end.
    pub fn single(
        name: &str,
        vessel: Vessel,
        inlet: Condition,
        outlet: Condition,
    ) -> Result<Network> {
        Network::new(
            vec![(name.to_string(), vessel)],
            vec![],
            vec![(name.to_string(), inlet)],
            vec![(name.to_string(), outlet)],
        )
    }

    fn from_spec(spec: NetworkSpec) -> Result<Network> {
        let nv = spec.vessels.len();
        if nv == 0 {
            return Err(Tg1dError::input(
                "network",
                "has no vessel -- give at least one",
            ));
        }
        if nv > MAX_VESSELS {
            return Err(Tg1dError::input(
                "network",
                format!("{nv} vessels is more than the {MAX_VESSELS} tg1d handles"),
            ));
        }
        let mut index = std::collections::HashMap::with_capacity(nv);
        for (i, (name, _)) in spec.vessels.iter().enumerate() {
            if name.is_empty() {
                return Err(Tg1dError::input(
                    "network",
                    format!("vessel {i} has an empty name -- name every vessel"),
                ));
            }
            if index.insert(name.as_str(), i).is_some() {
                return Err(Tg1dError::input(
                    "network",
                    format!("two vessels are named '{name}' -- give each vessel its own name"),
                ));
            }
            // (the vessel itself is valid: a Vessel is validated when it is made)
        }
        let rho0 = spec.vessels[0].1.rho;
        for (name, v) in &spec.vessels {
            if v.rho != rho0 {
                return Err(Tg1dError::input(
                    format!("vessel '{name}' density"),
                    format!(
                        "is {} but vessel '{}' has {rho0}: a network has one blood density -- give every vessel the same",
                        v.rho, spec.vessels[0].0
                    ),
                ));
            }
        }
        let find = |name: &str, what: &str| -> Result<usize> {
            index.get(name).copied().ok_or_else(|| {
                Tg1dError::input(
                    what.to_string(),
                    format!(
                        "names '{name}', which is no vessel of the network (vessels: {})",
                        short_list(spec.vessels.iter().map(|(n, _)| n.as_str()))
                    ),
                )
            })
        };
        // what sits at each end
        let mut at: Vec<[Vec<String>; 2]> = vec![[Vec::new(), Vec::new()]; nv];
        let mut ends: Vec<[Option<EndAt>; 2]> = vec![[None, None]; nv];
        let mut conditions = Vec::new();
        let side_ix = |s: Side| if s == Side::Inlet { 0 } else { 1 };
        for (list, side, what) in [
            (&spec.inlets, Side::Inlet, "inlet"),
            (&spec.outlets, Side::Outlet, "outlet"),
        ] {
            for (name, c) in list.iter() {
                let v = find(name, &format!("{what} condition"))?;
                at[v][side_ix(side)].push(format!("a {} condition", c.kind()));
                ends[v][side_ix(side)] = Some(EndAt::Condition(conditions.len()));
                conditions.push((v, side, c.clone()));
            }
        }
        let mut junction_ends = Vec::with_capacity(spec.junctions.len());
        for (j, jn) in spec.junctions.iter().enumerate() {
            let what = format!("junction {j} {}", jn.describe());
            let k = jn.parents.len() + jn.children.len();
            if k < 2 {
                return Err(Tg1dError::input(
                    what,
                    format!(
                        "joins {k} vessel end{} -- a junction joins at least two",
                        if k == 1 { "" } else { "s" }
                    ),
                ));
            }
            let mut je = Vec::with_capacity(k);
            for (names, side) in [(&jn.parents, Side::Outlet), (&jn.children, Side::Inlet)] {
                for name in names.iter() {
                    let v = find(name, &what)?;
                    if je.contains(&(v, side)) {
                        return Err(Tg1dError::input(
                            what,
                            format!("lists the {} of vessel '{name}' twice", end_name(side)),
                        ));
                    }
                    je.push((v, side));
                    at[v][side_ix(side)].push(format!("junction {j}"));
                    ends[v][side_ix(side)] = Some(EndAt::Junction(j));
                }
            }
            junction_ends.push(je);
        }
        let mut ends_ok = Vec::with_capacity(nv);
        for (v, (name, _)) in spec.vessels.iter().enumerate() {
            let mut pair = [EndAt::Junction(0); 2];
            for side in [Side::Inlet, Side::Outlet] {
                let list = &at[v][side_ix(side)];
                let fix = match side {
                    Side::Inlet => "give it an inlet condition or make it a child of a junction",
                    Side::Outlet => "give it an outlet condition or make it a parent of a junction",
                };
                if list.is_empty() {
                    return Err(Tg1dError::input(
                        format!("vessel '{name}' {}", end_name(side)),
                        format!("has no condition and no junction -- {fix}"),
                    ));
                }
                if list.len() > 1 {
                    return Err(Tg1dError::input(
                        format!("vessel '{name}' {}", end_name(side)),
                        format!(
                            "has {} ({}) -- an end takes exactly one condition or one junction",
                            list.len(),
                            list.join(" and ")
                        ),
                    ));
                }
                pair[side_ix(side)] = ends[v][side_ix(side)].expect("one entry");
            }
            ends_ok.push(pair);
        }
        if conditions.is_empty() {
            return Err(Tg1dError::input(
                "network",
                "has no boundary condition: the flow is undetermined -- give at least one inlet or outlet condition",
            ));
        }
        // every connected component reaches a condition
        let mut parent: Vec<usize> = (0..nv).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        for je in &junction_ends {
            let r0 = root(&mut parent, je[0].0);
            for &(v, _) in &je[1..] {
                let r = root(&mut parent, v);
                parent[r] = r0;
            }
        }
        let mut has_bc = vec![false; nv];
        for &(v, _, _) in &conditions {
            let r = root(&mut parent, v);
            has_bc[r] = true;
        }
        for v in 0..nv {
            let r = root(&mut parent, v);
            if !has_bc[r] {
                return Err(Tg1dError::input(
                    format!("vessel '{}'", spec.vessels[v].0),
                    "is not connected to any boundary condition (its part of the network is closed) -- give that part an inlet or outlet condition",
                ));
            }
        }
        // the conditions' values (their coverage of a run is the problem's to check)
        for &(v, side, ref c) in &conditions {
            let place = condition_place(&spec.vessels, nv, v, side);
            c.validate_values(&place, side == Side::Inlet)
                .map_err(|e| match c {
                    // (the other refusals name the place already)
                    Condition::Windkessel(_) if side == Side::Outlet => {
                        e.in_vessel(&spec.vessels[v].0, nv)
                    }
                    _ => e,
                })?;
        }
        Ok(Network {
            spec,
            ends: ends_ok,
            conditions,
            junction_ends,
        })
    }

    /// Number of vessels.
    pub fn len(&self) -> usize {
        self.spec.vessels.len()
    }

    /// Never true (a network has a vessel).
    pub fn is_empty(&self) -> bool {
        self.spec.vessels.is_empty()
    }

    /// The vessels' names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.spec.vessels.iter().map(|(n, _)| n.as_str())
    }

    /// Name of vessel v.
    pub fn name(&self, v: usize) -> &str {
        &self.spec.vessels[v].0
    }

    /// Vessel v.
    pub fn vessel(&self, v: usize) -> &Vessel {
        &self.spec.vessels[v].1
    }

    /// Index of the vessel named `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.spec.vessels.iter().position(|(n, _)| n == name)
    }

    /// The description (vessels, junctions, conditions) as given.
    pub fn spec(&self) -> &NetworkSpec {
        &self.spec
    }

    /// What sits at the start and the end of vessel v.
    pub fn ends(&self, v: usize) -> [EndAt; 2] {
        self.ends[v]
    }

    /// The condition at `side` of vessel v, if any.
    pub fn condition(&self, v: usize, side: Side) -> Option<&Condition> {
        match self.ends[v][if side == Side::Inlet { 0 } else { 1 }] {
            EndAt::Condition(c) => Some(&self.conditions[c].2),
            EndAt::Junction(_) => None,
        }
    }

    /// Every condition: (vessel, side, condition).
    pub fn conditions(&self) -> &[(usize, Side, Condition)] {
        &self.conditions
    }

    /// The junctions as given.
    pub fn junctions(&self) -> &[Junction] {
        &self.spec.junctions
    }

    /// The ends (vessel, side) of junction j: parents first, then children, in the order given.
    pub fn junction_ends(&self, j: usize) -> &[(usize, Side)] {
        &self.junction_ends[j]
    }

    /// The density (one for all vessels).
    pub fn density(&self) -> f64 {
        self.spec.vessels[0].1.rho
    }

    /// A copy with vessel v replaced (validated again).
    pub fn with_vessel(&self, v: usize, vessel: Vessel) -> Result<Network> {
        let mut spec = self.spec.clone();
        spec.vessels[v].1 = vessel;
        Network::from_spec(spec)
    }

    /// A copy with the condition at `side` of vessel v replaced (validated again).
    pub fn with_condition(&self, v: usize, side: Side, c: Condition) -> Result<Network> {
        let mut spec = self.spec.clone();
        let name = self.name(v).to_string();
        let list = match side {
            Side::Inlet => &mut spec.inlets,
            Side::Outlet => &mut spec.outlets,
        };
        match list.iter_mut().find(|(n, _)| *n == name) {
            Some(entry) => entry.1 = c,
            None => {
                return Err(Tg1dError::input(
                    format!("vessel '{name}' {}", end_name(side)),
                    "sits at a junction: it has no condition to replace",
                ))
            }
        }
        Network::from_spec(spec)
    }
}

/// How errors name the end `side` of vessel `v`: "inlet"/"outlet" for one vessel, else the
/// vessel's name and end.
fn condition_place(vessels: &[(String, Vessel)], nv: usize, v: usize, side: Side) -> String {
    if nv == 1 {
        side.name().to_string()
    } else {
        format!("vessel '{}' {}", vessels[v].0, end_name(side))
    }
}

fn short_list<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = names.take(11).collect();
    if v.len() > 10 {
        format!("{}, ...", v[..10].join(", "))
    } else {
        v.join(", ")
    }
}

/// A forward problem over a network: the network, one time step for all vessels, the step
/// count, and the initial state of every vessel (None: rest, `A = A0`, `Q = 0`). Valid by
/// construction ([`NetProblem::new`], the `with_*` methods and deserialization check it), so
/// its fields are private and read through accessors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NetProblemData")]
pub struct NetProblem {
    /// the network
    pub(crate) network: Network,
    /// time step
    pub(crate) dt: f64,
    /// number of steps
    pub(crate) n_steps: usize,
    /// initial (area, flux) of every vessel, in the network's order (None: rest)
    pub(crate) initial: Option<Vec<(Vec<f64>, Vec<f64>)>>,
}

/// The serialized form of a [`NetProblem`], validated into one on deserialization.
#[derive(Deserialize)]
struct NetProblemData {
    network: Network,
    dt: f64,
    n_steps: usize,
    #[serde(default)]
    initial: Option<Vec<(Vec<f64>, Vec<f64>)>>,
}

impl TryFrom<NetProblemData> for NetProblem {
    type Error = Tg1dError;
    fn try_from(d: NetProblemData) -> Result<NetProblem> {
        let p = NetProblem {
            network: d.network,
            dt: d.dt,
            n_steps: d.n_steps,
            initial: d.initial,
        };
        p.validate().map_err(crate::error::refused)?;
        Ok(p)
    }
}

impl NetProblem {
    /// Build and validate.
    pub fn new(
        network: Network,
        dt: f64,
        n_steps: usize,
        initial: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    ) -> Result<NetProblem> {
        let p = NetProblem {
            network,
            dt,
            n_steps,
            initial,
        };
        p.validate()?;
        Ok(p)
    }

    /// The network.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The time step.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The number of steps.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }

    /// The initial (area, flux) of every vessel, in the network's order (None: rest).
    pub fn initial(&self) -> Option<&[(Vec<f64>, Vec<f64>)]> {
        self.initial.as_deref()
    }

    /// This problem over another network (validated against the rest: the conditions'
    /// coverage of the run, the initial state's shape).
    pub fn with_network(mut self, network: Network) -> Result<NetProblem> {
        self.network = network;
        self.validate()?;
        Ok(self)
    }

    /// This problem with another time step and step count.
    pub fn with_time(mut self, dt: f64, n_steps: usize) -> Result<NetProblem> {
        self.dt = dt;
        self.n_steps = n_steps;
        self.validate()?;
        Ok(self)
    }

    /// This problem with `n_steps` steps.
    pub fn with_n_steps(self, n_steps: usize) -> Result<NetProblem> {
        let dt = self.dt;
        self.with_time(dt, n_steps)
    }

    /// This problem from another initial state, one (area, flux) per vessel (None: rest).
    pub fn with_initial(
        mut self,
        initial: Option<Vec<(Vec<f64>, Vec<f64>)>>,
    ) -> Result<NetProblem> {
        self.initial = initial;
        self.validate()?;
        Ok(self)
    }

    /// The network problem of a single-vessel problem (the vessel named `"vessel"`).
    pub fn from_problem(p: &Problem) -> Result<NetProblem> {
        let network = Network::single(
            "vessel",
            p.vessel.clone(),
            p.inlet.clone(),
            p.outlet.clone(),
        )?;
        let initial = match (&p.initial_area, &p.initial_flux) {
            (Some(a), Some(q)) => Some(vec![(a.clone(), q.clone())]),
            _ => None,
        };
        Ok(NetProblem {
            network,
            dt: p.dt,
            n_steps: p.n_steps,
            initial,
        })
    }

    /// Check the time step, the step count, every condition's coverage of the run and the
    /// initial state (the network checked itself when it was built). Every way of making a
    /// problem calls it, so the entry points do not.
    pub(crate) fn validate(&self) -> Result<()> {
        validate_time(self.dt, self.n_steps)?;
        let net = &self.network;
        let nv = net.len();
        // (the conditions' values were checked when the network was made)
        for &(v, side, ref c) in net.conditions() {
            c.validate_samples(
                &condition_place(&net.spec.vessels, nv, v, side),
                self.dt,
                self.n_steps,
            )?;
        }
        if let Some(init) = &self.initial {
            if init.len() != nv {
                return Err(Tg1dError::input(
                    "initial",
                    format!("has {} vessel states; the network has {nv} vessels -- give one (area, flux) per vessel", init.len()),
                ));
            }
            for (v, (a, q)) in init.iter().enumerate() {
                let what = if nv == 1 {
                    String::new()
                } else {
                    format!("vessel '{}' ", net.name(v))
                };
                validate_initial(&what, a, q, net.vessel(v).mesh.n_nodes())?;
            }
        }
        Ok(())
    }

    /// The initial state of vessel v.
    pub fn initial_state(&self, v: usize) -> (Vec<f64>, Vec<f64>) {
        match &self.initial {
            Some(init) => init[v].clone(),
            None => {
                let vs = self.network.vessel(v);
                (vs.a0.clone(), vec![0.0; vs.mesh.n_nodes()])
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::model::Series;

    fn vessel(rho: f64) -> Vessel {
        Vessel::builder(Mesh::uniform(0.0, 1.0, 4).unwrap(), vec![1.0; 5])
            .beta0(vec![1e5; 5])
            .friction(0.1)
            .density(rho)
            .build()
            .unwrap()
    }

    fn flux() -> Condition {
        Condition::Flux(Series::new("q", vec![0.0, 1.0], vec![0.0, 1.0], false).unwrap())
    }

    fn bif(
        junctions: Vec<Junction>,
        inlets: Vec<(&str, Condition)>,
        outlets: Vec<(&str, Condition)>,
    ) -> Result<Network> {
        let vs = ["p", "c1", "c2"]
            .iter()
            .map(|n| (n.to_string(), vessel(1.0)))
            .collect();
        Network::new(
            vs,
            junctions,
            inlets
                .into_iter()
                .map(|(n, c)| (n.to_string(), c))
                .collect(),
            outlets
                .into_iter()
                .map(|(n, c)| (n.to_string(), c))
                .collect(),
        )
    }

    fn says(r: Result<Network>, words: &[&str]) {
        let msg = r.unwrap_err().to_string();
        for w in words {
            assert!(msg.contains(w), "{msg:?} lacks {w:?}");
        }
    }

    #[test]
    fn a_valid_bifurcation() {
        let n = bif(
            vec![Junction::new(
                &["p"],
                &["c1", "c2"],
                JunctionPressure::Total,
            )],
            vec![("p", flux())],
            vec![
                ("c1", Condition::NonReflecting),
                ("c2", Condition::Reflection(0.3)),
            ],
        )
        .unwrap();
        assert_eq!(n.ends(0), [EndAt::Condition(0), EndAt::Junction(0)]);
        assert_eq!(
            n.junction_ends(0),
            &[(0, Side::Outlet), (1, Side::Inlet), (2, Side::Inlet)]
        );
        let json = serde_json::to_string(&n).unwrap();
        let back: Network = serde_json::from_str(&json).unwrap();
        assert_eq!(back, n);
    }

    #[test]
    fn graph_errors_name_the_vessel_and_the_end() {
        let j = || {
            vec![Junction::new(
                &["p"],
                &["c1", "c2"],
                JunctionPressure::Total,
            )]
        };
        let nr = || Condition::NonReflecting;
        says(
            bif(j(), vec![("p", flux())], vec![("c1", nr())]),
            &["vessel 'c2' end (z = L)", "no condition and no junction"],
        );
        says(
            bif(
                j(),
                vec![("p", flux()), ("c1", flux())],
                vec![("c1", nr()), ("c2", nr())],
            ),
            &["vessel 'c1' start (z = 0)", "has 2", "junction 0"],
        );
        says(
            bif(
                vec![Junction::new(
                    &["p"],
                    &["c1", "cx"],
                    JunctionPressure::Total,
                )],
                vec![("p", flux())],
                vec![],
            ),
            &["junction 0", "'cx'", "no vessel"],
        );
        says(
            bif(
                vec![Junction::new(&[], &[], JunctionPressure::Total)],
                vec![],
                vec![],
            ),
            &["junction 0", "joins 0 vessel ends"],
        );
        says(
            bif(j(), vec![("px", flux())], vec![]),
            &["inlet condition", "'px'"],
        );
        says(
            bif(
                vec![Junction::new(
                    &["p", "p"],
                    &["c1"],
                    JunctionPressure::Static,
                )],
                vec![],
                vec![],
            ),
            &["twice", "vessel 'p'"],
        );
        // a closed loop: p -> c1 -> p, c2 alone with its conditions
        let vs: Vec<(String, Vessel)> = ["p", "c1"]
            .iter()
            .map(|n| (n.to_string(), vessel(1.0)))
            .collect();
        says(
            Network::new(
                vs.clone(),
                vec![
                    Junction::new(&["p"], &["c1"], JunctionPressure::Total),
                    Junction::new(&["c1"], &["p"], JunctionPressure::Total),
                ],
                vec![],
                vec![],
            ),
            &["no boundary condition"],
        );
        let mut vs3 = vs;
        vs3.push(("x".into(), vessel(1.0)));
        says(
            Network::new(
                vs3,
                vec![
                    Junction::new(&["p"], &["c1"], JunctionPressure::Total),
                    Junction::new(&["c1"], &["p"], JunctionPressure::Total),
                ],
                vec![("x".into(), flux())],
                vec![("x".into(), nr())],
            ),
            &["vessel 'p'", "not connected to any boundary"],
        );
        // densities
        let vs = vec![
            ("a".to_string(), vessel(1.0)),
            ("b".to_string(), vessel(1.06)),
        ];
        says(
            Network::new(
                vs,
                vec![Junction::new(&["a"], &["b"], JunctionPressure::Total)],
                vec![("a".into(), flux())],
                vec![("b".into(), nr())],
            ),
            &["vessel 'b' density", "one blood density"],
        );
    }

    #[test]
    fn a_windkessel_at_a_start_is_refused() {
        let wk =
            Condition::Windkessel(crate::model::Windkessel::new(1.0, 1e-3, 10.0, 0.0).unwrap());
        let e = bif(
            vec![Junction::new(
                &["p"],
                &["c1", "c2"],
                JunctionPressure::Total,
            )],
            vec![("p", wk)],
            vec![
                ("c1", Condition::NonReflecting),
                ("c2", Condition::NonReflecting),
            ],
        )
        .unwrap_err()
        .to_string();
        // (refused by the network itself: it checks its conditions' values)
        assert!(
            e.contains("vessel 'p' start") && e.contains("outlet condition"),
            "{e}"
        );
    }
}
