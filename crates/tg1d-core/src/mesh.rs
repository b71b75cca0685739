//! The 1-D mesh of docs/model.md §2 and the nodal derivative of a P1 field.

use crate::error::{Result, Tg1dError};
use serde::{Deserialize, Serialize};

/// The largest number of elements of a mesh.
pub const MAX_ELEMENTS: usize = 10_000_000;

/// The fewest elements a mesh has (one interior node).
pub const MIN_ELEMENTS: usize = 2;

/// Nodes `z_0 < z_1 < ... < z_N` (N elements, N + 1 nodes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    z: Vec<f64>,
    h: Vec<f64>,
}

impl Mesh {
    /// A uniform mesh of `n_elements` elements on `[start, start + length]`.
    pub fn uniform(start: f64, length: f64, n_elements: usize) -> Result<Mesh> {
        if !(length > 0.0) || !length.is_finite() {
            return Err(Tg1dError::input(
                "length",
                format!("must be a finite number > 0 (got {length})"),
            ));
        }
        if !start.is_finite() {
            return Err(Tg1dError::input(
                "start",
                format!("must be finite (got {start})"),
            ));
        }
        if n_elements < MIN_ELEMENTS {
            return Err(Tg1dError::input(
                "n_elements",
                format!(
                    "the scheme needs at least {MIN_ELEMENTS} elements (one interior node); got {n_elements}"
                ),
            ));
        }
        if n_elements > MAX_ELEMENTS {
            return Err(Tg1dError::input(
                "n_elements",
                format!("{n_elements} elements is more than the {MAX_ELEMENTS} tg1d handles -- use a coarser mesh"),
            ));
        }
        let h = length / n_elements as f64;
        let z = (0..=n_elements).map(|i| start + h * i as f64).collect();
        let name = if (start + length).is_finite() {
            "n_elements"
        } else {
            "length"
        };
        Mesh::from_nodes(z).map_err(|e| match e {
            Tg1dError::Input { reason, .. } => Tg1dError::input(
                name,
                format!(
                    "the uniform nodes of [{start}, {start} + {length}] with {n_elements} elements are not \
                     representable as distinct finite numbers ({}) -- shift the vessel closer to 0 or use fewer elements",
                    reason.split(" -- ").next().unwrap_or(&reason)
                ),
            ),
            other => other,
        })
    }

    /// Check a mesh (its fields may come from deserialization).
    pub fn validate(&self) -> Result<()> {
        let m = Mesh::from_nodes(self.z.clone())?;
        if m.h != self.h {
            return Err(Tg1dError::input(
                "mesh",
                "element sizes do not match the nodes -- build the mesh with Mesh::from_nodes",
            ));
        }
        Ok(())
    }

    /// A mesh from explicit node coordinates (strictly increasing, finite, at least 3 nodes).
    pub fn from_nodes(z: Vec<f64>) -> Result<Mesh> {
        if z.len() < 3 {
            return Err(Tg1dError::input(
                "nodes",
                format!("need at least 3 nodes (2 elements); got {}", z.len()),
            ));
        }
        if z.len() > MAX_ELEMENTS + 1 {
            return Err(Tg1dError::input(
                "nodes",
                format!(
                    "{} nodes is more than the {} tg1d handles -- use a coarser mesh",
                    z.len(),
                    MAX_ELEMENTS + 1
                ),
            ));
        }
        if let Some(i) = z.iter().position(|v| !v.is_finite()) {
            return Err(Tg1dError::input(
                "nodes",
                format!("node {i} is {} -- give finite coordinates", z[i]),
            ));
        }
        let mut h = Vec::with_capacity(z.len() - 1);
        for i in 0..z.len() - 1 {
            let d = z[i + 1] - z[i];
            if !d.is_finite() {
                return Err(Tg1dError::input(
                    "nodes",
                    format!("the element between z[{i}] = {} and z[{}] = {} has a size that overflows -- use coordinates of moderate size", z[i], i + 1, z[i + 1]),
                ));
            }
            if !(d > 0.0) {
                return Err(Tg1dError::input(
                    "nodes",
                    format!(
                        "must be strictly increasing: z[{}] = {} and z[{}] = {} -- sort them and remove duplicates",
                        i,
                        z[i],
                        i + 1,
                        z[i + 1]
                    ),
                ));
            }
            h.push(d);
        }
        Ok(Mesh { z, h })
    }

    /// Node coordinates.
    pub fn z(&self) -> &[f64] {
        &self.z
    }
    /// Element sizes `h_{i+1/2} = z_{i+1} - z_i`.
    pub fn h(&self) -> &[f64] {
        &self.h
    }
    /// Number of nodes N + 1.
    pub fn n_nodes(&self) -> usize {
        self.z.len()
    }
    /// Number of elements N.
    pub fn n_elements(&self) -> usize {
        self.h.len()
    }
    /// Length of the vessel.
    pub fn length(&self) -> f64 {
        self.z[self.z.len() - 1] - self.z[0]
    }

    /// Nodal derivative `D f` of docs/model.md §2: central at interior nodes
    /// `(f_{i+1} - f_{i-1}) / (z_{i+1} - z_{i-1})`, one-sided at the two ends.
    pub fn derivative(&self, f: &[f64]) -> Vec<f64> {
        let n = self.z.len();
        debug_assert_eq!(f.len(), n);
        let mut d = vec![0.0; n];
        d[0] = (f[1] - f[0]) / self.h[0];
        for i in 1..n - 1 {
            d[i] = (f[i + 1] - f[i - 1]) / (self.z[i + 1] - self.z[i - 1]);
        }
        d[n - 1] = (f[n - 1] - f[n - 2]) / self.h[n - 2];
        d
    }

    /// `D^T g`: the transpose of [`Mesh::derivative`], accumulated into `out`.
    pub fn derivative_transpose_add(&self, g: &[f64], out: &mut [f64]) {
        let n = self.z.len();
        let w0 = g[0] / self.h[0];
        out[1] += w0;
        out[0] -= w0;
        for i in 1..n - 1 {
            let w = g[i] / (self.z[i + 1] - self.z[i - 1]);
            out[i + 1] += w;
            out[i - 1] -= w;
        }
        let wn = g[n - 1] / self.h[n - 2];
        out[n - 1] += wn;
        out[n - 2] -= wn;
    }

    /// The element containing `z` and the P1 weight of its right node:
    /// `f(z) = (1 - s) f_e + s f_{e+1}`. `None` outside the mesh.
    pub fn locate(&self, z: f64) -> Option<(usize, f64)> {
        let n = self.z.len();
        if !(z >= self.z[0] && z <= self.z[n - 1]) {
            return None;
        }
        // partition_point: first node > z
        let k = self.z.partition_point(|&v| v <= z);
        let e = k.saturating_sub(1).min(n - 2);
        let s = (z - self.z[e]) / self.h[e];
        Some((e, s.clamp(0.0, 1.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivative_transpose_is_the_adjoint() {
        let m = Mesh::from_nodes(vec![0.0, 0.1, 0.35, 0.4, 0.9, 1.0]).unwrap();
        let f = [0.3, -1.2, 2.0, 0.7, 0.1, 5.0];
        let g = [1.0, 0.5, -0.25, 3.0, 2.0, -1.5];
        let df = m.derivative(&f);
        let mut dtg = vec![0.0; 6];
        m.derivative_transpose_add(&g, &mut dtg);
        let lhs: f64 = df.iter().zip(&g).map(|(a, b)| a * b).sum();
        let rhs: f64 = f.iter().zip(&dtg).map(|(a, b)| a * b).sum();
        assert!((lhs - rhs).abs() < 1e-13 * lhs.abs().max(1.0));
    }

    #[test]
    fn derivative_is_exact_for_linear_fields() {
        let m = Mesh::from_nodes(vec![0.0, 0.1, 0.35, 0.4, 0.9, 1.0]).unwrap();
        let f: Vec<f64> = m.z().iter().map(|z| 2.0 - 3.0 * z).collect();
        for d in m.derivative(&f) {
            assert!((d + 3.0).abs() < 1e-13);
        }
    }

    #[test]
    fn locate_finds_elements() {
        let m = Mesh::uniform(0.5, 4.0, 128).unwrap();
        assert_eq!(m.locate(0.5), Some((0, 0.0)));
        assert_eq!(m.locate(4.5), Some((127, 1.0)));
        let (e, s) = m.locate(2.5).unwrap();
        assert!(e == 64 && s == 0.0 || e == 63 && (s - 1.0).abs() < 1e-12);
        assert_eq!(m.locate(4.6), None);
    }

    #[test]
    fn bad_meshes_are_rejected() {
        let e = Mesh::from_nodes(vec![0.0, 1.0, 1.0]).unwrap_err();
        assert!(
            e.to_string().contains("strictly increasing") && e.to_string().contains("z[1]"),
            "{e}"
        );
        let e = Mesh::uniform(0.0, -1.0, 10).unwrap_err();
        assert!(e.to_string().contains("length"), "{e}");
        let e = Mesh::uniform(0.0, 1.0, 1).unwrap_err();
        assert!(e.to_string().contains("at least 2 elements"), "{e}");
        let e = Mesh::from_nodes(vec![0.0, f64::NAN, 1.0]).unwrap_err();
        assert!(e.to_string().contains("node 1"), "{e}");
    }
}
