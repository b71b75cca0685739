//! One openBF vessel entry into a tg1d vessel and its outlet condition (docs/model.md §10, the
//! visco-elastic keys §14).

use super::read::yaml_text;
use super::*;
use crate::model::Windkessel;

impl<'a> Ctx<'a> {
    /// The vessel of entry `m`, on openBF's mesh or on `cells` uniform elements.
    pub(super) fn vessel(
        &self,
        m: &Map,
        rho: f64,
        mu: f64,
        cells: Option<usize>,
    ) -> Result<Vessel> {
        let l_si = self.positive(m, "L", "the length in m")?;
        let e = self.positive(m, "E", "Young's modulus of the wall in Pa")? * PA_TO_CGS;
        let r0 = self.num_opt(m, "R0")?;
        let rp = self.num_opt(m, "Rp")?;
        let rd = self.num_opt(m, "Rd")?;
        let (rp, rd) = match (r0, rp, rd) {
            (Some(r), None, None) => (r, r),
            (None, Some(p), Some(d)) => (p, d),
            (None, Some(p), None) => (p, p),
            (None, None, Some(_)) => {
                return Err(self.err(
                    &m.place,
                    "Rd",
                    "comes without `Rp` -- give `Rp` (proximal) and `Rd` (distal), or `R0`",
                ))
            }
            (None, None, None) => {
                return Err(self.err(
                    &m.place,
                    "R0",
                    "is missing -- give the lumen radius `R0`, or `Rp` and `Rd` (m)",
                ))
            }
            _ => {
                return Err(self.err(
                    &m.place,
                    "R0",
                    "is given with `Rp`/`Rd` -- give either `R0` or `Rp` and `Rd`",
                ))
            }
        };
        for (k, r) in [("Rp", rp), ("Rd", rd)] {
            if !(r > 0.0) {
                return Err(self.err(&m.place, k, format!("the radius must be > 0 (got {r})")));
            }
        }
        let h0_si = match self.num_opt(m, "h0")? {
            Some(h) if h > 0.0 => h,
            Some(h) => return Err(self.err(&m.place, "h0", format!("must be > 0 (got {h})"))),
            None => avolio_h0(0.5 * (rp + rd)),
        };
        let m_file = self.int_opt(m, "M")?;
        if let Some(k) = m_file {
            if k < 1 {
                return Err(self.err(&m.place, "M", format!("must be >= 1 (got {k})")));
            }
        }
        let n_el = cells.unwrap_or_else(|| mesh_cells(l_si, m_file.map(|k| k as usize)));
        let gamma = self
            .num_opt(m, "gamma_profile")?
            .unwrap_or(DEFAULT_GAMMA_PROFILE);
        if !(gamma > -2.0) {
            return Err(self.err(
                &m.place,
                "gamma_profile",
                format!("must be > -2 (got {gamma})"),
            ));
        }
        let pext = self.num_opt(m, "Pext")?.unwrap_or(0.0) * PA_TO_CGS;
        let len = l_si * M_TO_CM;
        let mesh = Mesh::uniform(0.0, len, n_el).map_err(|e| self.err(&m.place, "L", e))?;
        let (rp, rd, h0) = (rp * M_TO_CM, rd * M_TO_CM, h0_si * M_TO_CM);
        let radius: Vec<f64> = mesh
            .z()
            .iter()
            .map(|&z| rp + (rd - rp) * (z / len))
            .collect();
        let a0 = radius
            .iter()
            .map(|r| std::f64::consts::PI * r * r)
            .collect();
        let beta0 = radius.iter().map(|r| 4.0 / 3.0 * e * h0 / r).collect();
        let kr = 2.0 * (gamma + 2.0) * std::f64::consts::PI * mu / rho;
        let gamma_v = self.wall_viscosity(m, &radius, h0_si, rho)?;
        Vessel::builder(mesh, a0)
            .beta0(beta0)
            .friction(kr)
            .density(rho)
            .external_pressure(pext)
            .build()
            .and_then(|v| v.with_wall_viscosity(gamma_v))
            .map_err(|e| self.err(&m.place, "vessel", e))
    }

    /// The Kelvin–Voigt coefficient `Gamma` (g/s) at every node of radius `radius` (cm), from
    /// the vessel's `visco-elastic`, `phi` or `Cv` (docs/model.md §10, §14); empty for an
    /// elastic wall.
    pub(super) fn wall_viscosity(
        &self,
        m: &Map,
        radius: &[f64],
        h0_si: f64,
        rho: f64,
    ) -> Result<Vec<f64>> {
        let flag = match self.get(m, "visco_elastic") {
            None => None,
            Some((_, Yaml::Boolean(b))) => Some(*b),
            Some((raw, v)) => {
                return Err(self.err(
                    &m.place,
                    raw,
                    format!("must be true or false (got {})", yaml_text(v)),
                ))
            }
        };
        let phi = self.num_opt(m, "phi")?.filter(|x| *x != 0.0);
        let cv = self.num_opt(m, "Cv")?.filter(|x| *x != 0.0);
        for (k, x) in [("phi", phi), ("Cv", cv)] {
            if let Some(x) = x {
                if !(x > 0.0) {
                    return Err(self.err(&m.place, k, format!("must be >= 0 (got {x})")));
                }
                if flag == Some(false) {
                    return Err(self.err(
                        &m.place,
                        k,
                        format!("is {x} but `visco-elastic: false` -- remove one of the two"),
                    ));
                }
            }
        }
        let r_si = radius.iter().map(|r| r / M_TO_CM);
        Ok(match (phi, cv, flag) {
            (Some(_), Some(_), _) => {
                return Err(self.err(
                    &m.place,
                    "phi",
                    "is given with `Cv` -- give one of them (Gamma = (2/3) sqrt(pi) phi h0, or Gamma = Cv rho sqrt(A0))",
                ))
            }
            (Some(phi), None, _) => {
                let g = openbf_gamma_from_phi(phi, h0_si) * GAMMA_SI_TO_CGS;
                vec![g; radius.len()]
            }
            (None, Some(cv), _) => r_si
                .map(|r| cv * rho * 1e3 * std::f64::consts::PI.sqrt() * r * GAMMA_SI_TO_CGS)
                .collect(),
            (None, None, Some(true)) => {
                self.note(format!(
                    "{}: `visco-elastic: true` without `phi` or `Cv` takes openBF's built-in wall \
                     viscosity Gamma = 0.6 + 0.00075 / R0 (SI, current src/vessel.jl)",
                    m.place
                ));
                r_si.map(|r| openbf_default_gamma(r) * GAMMA_SI_TO_CGS).collect()
            }
            (None, None, _) => Vec::new(),
        })
    }

    /// The flux series of an inlet vessel and the cycle period of its file.
    pub(super) fn inlet(&self, m: &Map, project: &str, top: Option<&str>) -> Result<(Series, f64)> {
        if let Some(kind) = self.string_opt(m, "inlet")? {
            if kind.trim() != "Q" {
                return Err(self.err(
                    &m.place,
                    "inlet",
                    format!(
                        "inlet `{kind}` is not supported -- tg1d reads flux inlets, `inlet: Q`"
                    ),
                ));
            }
        }
        self.int_opt(m, "inlet_number")?;
        let (file, key) = match (self.string_opt(m, "inlet_file")?, top) {
            (Some(f), _) => (f, "inlet file"),
            (None, Some(f)) => (f.to_string(), "inlet_file"),
            (None, None) if !project.is_empty() => (format!("{project}_inlet.dat"), "project_name"),
            (None, None) => {
                return Err(self.err(
                    &m.place,
                    "inlet_file",
                    "the vessel is an inlet and no inlet file is named -- give `inlet_file` (top level) or `inlet file` (this vessel)",
                ))
            }
        };
        let path = self.base_dir.join(&file);
        let (t, q, notes) = read_inlet(&path).map_err(|reason| {
            Tg1dError::data(
                format!("openBF inlet file {}", path.display()),
                format!(
                    "(named by `{key}` in {}, for {}): {reason}",
                    self.file, m.place
                ),
            )
        })?;
        for n in notes {
            self.note(format!("inlet file {} ({}): {n}", path.display(), m.place));
        }
        let period = *t.last().unwrap();
        let series = Series::new(&format!("inlet of {}", m.place), t, q, true)?;
        Ok((series, period))
    }

    pub(super) fn outlet(&self, m: &Map, node: i64) -> Result<Condition> {
        let kind = self.string_opt(m, "outlet")?;
        let has = |k: &str| self.get(m, k).is_some();
        let kind = match kind.as_deref().map(str::trim) {
            Some("wk3") if !has("R2") => {
                self.note(format!(
                    "{}: `outlet: wk3` without `R2` read as a wk2 (R1 the resistance, no proximal resistance)",
                    m.place
                ));
                "wk2"
            }
            Some(k @ ("wk3" | "wk2" | "reflection")) => k,
            Some(other) => {
                return Err(self.err(
                    &m.place,
                    "outlet",
                    format!("outlet `{other}` is not known -- use wk3 (R1, R2, Cc), wk2 (R1, Cc) or reflection (Rt)"),
                ))
            }
            None if has("R2") => "wk3",
            None if has("R1") || has("Cc") => "wk2",
            None if has("Rt") => "reflection",
            None => {
                return Err(self.err(
                    &m.place,
                    "outlet",
                    format!(
                        "the vessel ends at node {node}, where no vessel starts, and has no outlet condition -- \
                         give `Rt` (reflection), `R1` and `Cc` (wk2) or `R1`, `R2` and `Cc` (wk3)"
                    ),
                ))
            }
        };
        let forbid = |keys: &[&str]| -> Result<()> {
            for k in keys {
                if let Some((raw, _)) = self.get(m, k) {
                    return Err(self.err(
                        &m.place,
                        raw,
                        format!("does not belong to a {kind} outlet -- remove `{raw}` or change the outlet"),
                    ));
                }
            }
            Ok(())
        };
        let p_out = self.num_opt(m, "Pout")?.unwrap_or(0.0) * PA_TO_CGS;
        let wk = |r1: f64, c: f64, r2: f64| {
            Windkessel::new(r1, c, r2, p_out)
                .map_err(|e| self.err(&m.place, "outlet", e))
                .map(Condition::Windkessel)
        };
        match kind {
            "reflection" => {
                forbid(&["R1", "R2", "Cc", "Pout"])?;
                let rt = self.num(m, "Rt", "the reflection coefficient in [-1, 1]")?;
                if !(-1.0..=1.0).contains(&rt) {
                    return Err(self.err(
                        &m.place,
                        "Rt",
                        format!("must lie in [-1, 1] (got {rt})"),
                    ));
                }
                Ok(Condition::Reflection(rt))
            }
            "wk2" => {
                forbid(&["Rt", "R2"])?;
                let r = self.positive(m, "R1", "the peripheral resistance in Pa s/m^3")?
                    * RES_SI_TO_CGS;
                let c =
                    self.positive(m, "Cc", "the peripheral compliance in m^3/Pa")? * COMP_SI_TO_CGS;
                wk(0.0, c, r)
            }
            _ => {
                forbid(&["Rt"])?;
                let r1 = self.num(m, "R1", "the proximal resistance in Pa s/m^3")?;
                if !(r1 >= 0.0) {
                    return Err(self.err(&m.place, "R1", format!("must be >= 0 (got {r1})")));
                }
                let r2 =
                    self.positive(m, "R2", "the distal resistance in Pa s/m^3")? * RES_SI_TO_CGS;
                let c =
                    self.positive(m, "Cc", "the peripheral compliance in m^3/Pa")? * COMP_SI_TO_CGS;
                wk(r1 * RES_SI_TO_CGS, c, r2)
            }
        }
    }
}

/// kg/s (SI) -> g/s (CGS): the unit of the Kelvin–Voigt coefficient `Gamma`.
const GAMMA_SI_TO_CGS: f64 = 1e3;

/// openBF's built-in wall viscosity for `visco-elastic: true` (current `src/vessel.jl`):
/// `Gamma = b0 + b1 / (2 R0)`, `b0 = 0.6`, `b1 = 0.0015` (SI: kg/s, with `R0` in m).
pub fn openbf_default_gamma(r0_si: f64) -> f64 {
    0.6 + 0.0015 * 0.5 / r0_si
}

/// `Gamma = (2/3) sqrt(pi) phi h0` (SI), the Kelvin–Voigt coefficient of a thin wall of viscosity
/// `phi` (Pa s) and thickness `h0` (m) (Alastruey et al. 2011, J Biomech 44:2250).
pub fn openbf_gamma_from_phi(phi: f64, h0_si: f64) -> f64 {
    2.0 / 3.0 * std::f64::consts::PI.sqrt() * phi * h0_si
}
