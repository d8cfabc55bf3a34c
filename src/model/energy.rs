//! Energy and gradient kernels (per edge, per hinge) and the fused, parallel evaluation over the
//! whole shell.
//!
//! Hinge geometry (see [`crate::mesh::Hinge`]): shared edge e = x_j - x_i, face A = (i, j, k),
//! face B = (j, i, l); unnormalized outward normals N_A = e x (x_k - x_i),
//! N_B = (x_l - x_i) x e. cos theta = N_A.N_B / (|N_A||N_B|) and
//! sin theta = (N_A x N_B).e / (|N_A||N_B||e|), positive on a convex hinge.
//! Gradient of theta (derived by moving one vertex at a time, checked by finite differences):
//! dtheta/dx_k = -|e| N_A/|N_A|^2, dtheta/dx_l = -|e| N_B/|N_B|^2, and with
//! t_A = (x_k - x_i).e/|e|^2, t_B = (x_l - x_i).e/|e|^2,
//! dtheta/dx_i = -(1 - t_A) dtheta/dx_k - (1 - t_B) dtheta/dx_l,
//! dtheta/dx_j = -t_A dtheta/dx_k - t_B dtheta/dx_l.
//! A collapsed face (|N| = 0) gives a non-finite energy: solvers treat that as a failed trial
//! point (MODEL-NOTES 6), never as a value.

use super::{barrier, Model};
use crate::mesh::{add, cross, dot, scale, sub};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Elastic energy split into its two parts, in units of rho_ex.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyParts {
    pub stretch: f64,
    pub bend: f64,
    /// Area-barrier energy ([`super::barrier`]); 0 unless a face is below its threshold.
    #[serde(default)]
    pub barrier: f64,
}

impl EnergyParts {
    /// Stretch + bend + barrier: the energy the solvers minimize.
    pub fn total(&self) -> f64 {
        self.stretch + self.bend + self.barrier
    }

    /// Stretch + bend: the elastic energy of the paper's Eq. 1 (what its numbers compare with).
    pub fn elastic(&self) -> f64 {
        self.stretch + self.bend
    }
}

impl std::ops::Add for EnergyParts {
    type Output = EnergyParts;
    fn add(self, o: EnergyParts) -> EnergyParts {
        EnergyParts {
            stretch: self.stretch + o.stretch,
            bend: self.bend + o.bend,
            barrier: self.barrier + o.barrier,
        }
    }
}

/// Number of chunks of the default [`Workspace`]: the energy loop's parallelism (more threads
/// than this do not speed up one evaluation; sweeps run one point per core pair instead).
/// Fixed, not taken from the thread count, so that results do not depend on it. Two, because
/// every committed result was computed on a two-core machine when the chunk count was the
/// thread count: with two chunks those results stay bit-reproducible on any machine.
pub const GRADIENT_CHUNKS: usize = 2;

/// Scratch buffers for the parallel gradient (one full-length buffer per chunk), allocated once
/// so that evaluations allocate nothing.
#[derive(Clone, Debug)]
pub struct Workspace {
    bufs: Vec<Vec<f64>>,
}

impl Workspace {
    /// Workspace for `model` with [`GRADIENT_CHUNKS`] chunks, whatever the number of rayon
    /// threads: the chunks fix the order of every floating-point sum, so the energy, the
    /// gradient and every pathway built on them are bit-identical on 1, 2 or 64 threads.
    pub fn new(model: &Model) -> Workspace {
        Workspace::with_chunks(model, GRADIENT_CHUNKS)
    }

    /// Workspace with an explicit number of chunks (1 = serial evaluation).
    pub fn with_chunks(model: &Model, chunks: usize) -> Workspace {
        let chunks = chunks.max(1);
        Workspace {
            bufs: (0..chunks.saturating_sub(1))
                .map(|_| vec![0.0; model.dim()])
                .collect(),
        }
    }
}

#[inline(always)]
pub(crate) fn load(x: &[f64], i: u32) -> [f64; 3] {
    let i = 3 * i as usize;
    [x[i], x[i + 1], x[i + 2]]
}

#[inline(always)]
fn accumulate(g: &mut [f64], i: u32, v: [f64; 3]) {
    let i = 3 * i as usize;
    g[i] += v[0];
    g[i + 1] += v[1];
    g[i + 2] += v[2];
}

/// cos and sin of the signed dihedral angle of hinge `q = [i, j, k, l]` at positions `x`.
pub(crate) fn hinge_cos_sin(x: &[f64], q: [u32; 4]) -> (f64, f64) {
    let xi = load(x, q[0]);
    let e = sub(load(x, q[1]), xi);
    let na = cross(e, sub(load(x, q[2]), xi));
    let nb = cross(sub(load(x, q[3]), xi), e);
    let inv = 1.0 / (dot(na, na) * dot(nb, nb)).sqrt();
    let c = dot(na, nb) * inv;
    let s = dot(cross(na, nb), e) * inv / dot(e, e).sqrt();
    (c, s)
}

/// 1 - cos(d) from cos(d) and sin(d), without cancellation near d = 0:
/// sin^2 / (1 + cos) where cos > 0 (so the rest state gives zero to relative rounding).
#[inline(always)]
pub(crate) fn one_minus_cos(cos_d: f64, sin_d: f64) -> f64 {
    if cos_d > 0.0 {
        sin_d * sin_d / (1.0 + cos_d)
    } else {
        1.0 - cos_d
    }
}

/// Stretching energy of one edge and its gradient with respect to the first endpoint
/// (the second endpoint's gradient is the negative).
#[inline(always)]
fn edge_kernel(xi: [f64; 3], xj: [f64; 3], l0: f64, eps: f64) -> (f64, [f64; 3]) {
    let d = sub(xi, xj);
    let l = dot(d, d).sqrt();
    let dl = l - l0;
    (0.5 * eps * dl * dl, scale(d, eps * dl / l))
}

/// Bending energy of one hinge and its gradient with respect to (x_i, x_j, x_k, x_l).
#[inline(always)]
fn hinge_kernel(x: [[f64; 3]; 4], cos0: f64, sin0: f64, rho: f64) -> (f64, [[f64; 3]; 4]) {
    let [xi, xj, xk, xl] = x;
    let e = sub(xj, xi);
    let a = sub(xk, xi);
    let b = sub(xl, xi);
    let na = cross(e, a);
    let nb = cross(b, e);
    // Three divisions and two square roots per hinge (the kernel's latency-bound part).
    let r_na2 = 1.0 / dot(na, na);
    let r_nb2 = 1.0 / dot(nb, nb);
    let r_e2 = 1.0 / dot(e, e);
    let inv = (r_na2 * r_nb2).sqrt();
    let r_le = r_e2.sqrt();
    let le = dot(e, e) * r_le;
    let c = dot(na, nb) * inv;
    let s = dot(cross(na, nb), e) * inv * r_le;
    // 1 - cos(theta - theta0) and its theta-derivative sin(theta - theta0).
    let (cd, sd) = (c * cos0 + s * sin0, s * cos0 - c * sin0);
    let energy = rho * one_minus_cos(cd, sd);
    let de = rho * sd;
    let gk = scale(na, -de * le * r_na2);
    let gl = scale(nb, -de * le * r_nb2);
    let ta = dot(a, e) * r_e2;
    let tb = dot(b, e) * r_e2;
    let gi = add(scale(gk, ta - 1.0), scale(gl, tb - 1.0));
    let gj = add(scale(gk, -ta), scale(gl, -tb));
    (energy, [gi, gj, gk, gl])
}

impl Model {
    /// Elastic energy at `x` (flat, length 3 V).
    pub fn energy(&self, x: &[f64]) -> EnergyParts {
        let stretch = self
            .edges
            .iter()
            .zip(self.l0.iter().zip(&self.eps))
            .map(|(e, (&l0, &eps))| edge_kernel(load(x, e[0]), load(x, e[1]), l0, eps).0)
            .sum();
        let bend = (0..self.hinges.len())
            .map(|h| {
                let (c, s) = hinge_cos_sin(x, self.hinges[h]);
                let (c0, s0) = (self.cos0[h], self.sin0[h]);
                self.rho[h] * one_minus_cos(c * c0 + s * s0, s * c0 - c * s0)
            })
            .sum();
        let barrier = match self.area_barrier {
            Some(sh) => (0..self.faces.len())
                .map(|f| {
                    let p = self.faces[f].map(|v| load(x, v));
                    let s = barrier::area_ratio(p, self.area0[f]);
                    self.kappa_face[f] * barrier::profile(s, sh).0
                })
                .sum(),
            None => 0.0,
        };
        EnergyParts {
            stretch,
            bend,
            barrier,
        }
    }

    /// Energy of the edges `er` and hinges `hr`, with their gradient added into `g`.
    fn energy_grad_range(
        &self,
        x: &[f64],
        g: &mut [f64],
        er: std::ops::Range<usize>,
        hr: std::ops::Range<usize>,
        fr: std::ops::Range<usize>,
    ) -> EnergyParts {
        let mut stretch = 0.0;
        for e in er {
            let [i, j] = self.edges[e];
            let (en, gi) = edge_kernel(load(x, i), load(x, j), self.l0[e], self.eps[e]);
            stretch += en;
            accumulate(g, i, gi);
            accumulate(g, j, scale(gi, -1.0));
        }
        let mut bend = 0.0;
        for h in hr {
            let q = self.hinges[h];
            let pos = [load(x, q[0]), load(x, q[1]), load(x, q[2]), load(x, q[3])];
            let (en, gr) = hinge_kernel(pos, self.cos0[h], self.sin0[h], self.rho[h]);
            bend += en;
            for (v, gv) in q.iter().zip(gr) {
                accumulate(g, *v, gv);
            }
        }
        let mut energy_barrier = 0.0;
        if let Some(sh) = self.area_barrier {
            for f in fr {
                let fc = self.faces[f];
                let p = fc.map(|v| load(x, v));
                let (en, gr) = barrier::face_kernel(p, self.area0[f], sh, self.kappa_face[f]);
                if en != 0.0 {
                    energy_barrier += en;
                    for (v, gv) in fc.iter().zip(gr) {
                        accumulate(g, *v, gv);
                    }
                }
            }
        }
        EnergyParts {
            stretch,
            bend,
            barrier: energy_barrier,
        }
    }

    /// Energy at `x` with its gradient written into `g` (overwritten). Uses the chunks of
    /// `ws` in parallel; allocation-free. A collapsed face makes the result non-finite.
    pub fn energy_grad(&self, x: &[f64], g: &mut [f64], ws: &mut Workspace) -> EnergyParts {
        debug_assert_eq!(x.len(), self.dim());
        debug_assert_eq!(g.len(), self.dim());
        g.fill(0.0);
        let chunks = ws.bufs.len() + 1;
        if chunks == 1 {
            return self.energy_grad_range(
                x,
                g,
                0..self.edges.len(),
                0..self.hinges.len(),
                0..self.faces.len(),
            );
        }
        let ne = self.edges.len();
        let nh = self.hinges.len();
        let nf = self.faces.len();
        let range = |n: usize, c: usize| (n * c / chunks)..(n * (c + 1) / chunks);
        let (first, rest) = (g, &mut ws.bufs);
        // The chunks' energies are collected in chunk order and summed serially (a rayon
        // reduce would associate them in an order set by work stealing).
        let (e0, erest) = rayon::join(
            || self.energy_grad_range(x, first, range(ne, 0), range(nh, 0), range(nf, 0)),
            || {
                rest.par_iter_mut()
                    .enumerate()
                    .map(|(c, buf)| {
                        buf.fill(0.0);
                        self.energy_grad_range(
                            x,
                            buf,
                            range(ne, c + 1),
                            range(nh, c + 1),
                            range(nf, c + 1),
                        )
                    })
                    .collect::<Vec<EnergyParts>>()
            },
        );
        let erest = erest.into_iter().fold(EnergyParts::default(), |a, b| a + b);
        let bufs = &ws.bufs;
        first
            .par_chunks_mut(4096)
            .enumerate()
            .for_each(|(blk, gc)| {
                let off = blk * 4096;
                let len = gc.len();
                for buf in bufs {
                    for (gi, bi) in gc.iter_mut().zip(&buf[off..off + len]) {
                        *gi += bi;
                    }
                }
            });
        e0 + erest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testutil::{perturbed, sphere_with_topology};
    use crate::model::Material;

    fn model(levels: usize, f: f64) -> (crate::mesh::Mesh, Model) {
        let (m, t) = sphere_with_topology(levels);
        let model = Model::new(&m, &t, Material { gamma: 500.0, f }).unwrap();
        (m, model)
    }

    #[test]
    fn zero_energy_and_gradient_at_rest() {
        let (m, model) = model(3, 0.05);
        let mut g = vec![1.0; model.dim()];
        let mut ws = Workspace::new(&model);
        let e = model.energy_grad(m.flat(), &mut g, &mut ws);
        assert!(e.total().abs() < 1e-20, "{e:?}");
        let gmax = g.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        assert!(gmax < 1e-12, "gradient at rest {gmax}");
    }

    #[test]
    fn gradient_matches_central_differences() {
        let (m, model) = model(2, 0.1);
        for seed in 0..3 {
            let x = perturbed(m.flat(), 0.05, seed);
            let mut g = vec![0.0; model.dim()];
            let mut ws = Workspace::with_chunks(&model, 1);
            model.energy_grad(&x, &mut g, &mut ws);
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            let gnorm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            for i in 0..x.len() {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[i] += h;
                xm[i] -= h;
                let fd = (model.energy(&xp).total() - model.energy(&xm).total()) / (2.0 * h);
                worst = worst.max((fd - g[i]).abs());
            }
            assert!(
                worst / gnorm <= 1e-6,
                "seed {seed}: max |fd - g| / |g| = {}",
                worst / gnorm
            );
        }
    }

    #[test]
    fn parallel_and_serial_gradients_agree() {
        let (m, model) = model(3, 0.1);
        let x = perturbed(m.flat(), 0.02, 9);
        let mut g1 = vec![0.0; model.dim()];
        let mut g4 = vec![0.0; model.dim()];
        let e1 = model.energy_grad(&x, &mut g1, &mut Workspace::with_chunks(&model, 1));
        let e4 = model.energy_grad(&x, &mut g4, &mut Workspace::with_chunks(&model, 4));
        let e0 = model.energy(&x);
        assert!((e1.total() - e4.total()).abs() <= 1e-12 * e1.total());
        assert!((e1.total() - e0.total()).abs() <= 1e-12 * e1.total());
        for (a, b) in g1.iter().zip(&g4) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()));
        }
    }

    /// The default workspace gives bit-identical energies and gradients on any thread count
    /// (fixed chunks, fixed summation order), so pathways do not depend on the machine.
    #[test]
    fn default_workspace_is_independent_of_the_thread_count() {
        let (m, model) = model(3, 0.1);
        let x = perturbed(m.flat(), 0.02, 5);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut g = vec![0.0; model.dim()];
                let e = model.energy_grad(&x, &mut g, &mut Workspace::new(&model));
                (
                    e.total().to_bits(),
                    g.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                )
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }

    #[test]
    fn invariant_under_rigid_motion() {
        let (m, model) = model(2, 0.3);
        let x = perturbed(m.flat(), 0.05, 4);
        let e = model.energy(&x).total();
        let (ca, sa) = (0.7f64.cos(), 0.7f64.sin());
        let (cb, sb) = (0.3f64.cos(), 0.3f64.sin());
        let moved: Vec<f64> = x
            .chunks(3)
            .flat_map(|p| {
                let q = [ca * p[0] - sa * p[1], sa * p[0] + ca * p[1], p[2]];
                let r = [q[0], cb * q[1] - sb * q[2], sb * q[1] + cb * q[2]];
                [r[0] + 1.5, r[1] - 0.25, r[2] + 3.0]
            })
            .collect();
        let e2 = model.energy(&moved).total();
        assert!((e - e2).abs() <= 1e-10 * e, "{e} vs {e2}");
    }

    #[test]
    fn uniform_scaling_of_homogeneous_shell() {
        let (m, model) = model(3, 1.0);
        for s in [0.9, 1.07] {
            let x: Vec<f64> = m.flat().iter().map(|c| c * s).collect();
            let e = model.energy(&x);
            let sum_l0sq: f64 = model.l0.iter().map(|l| l * l).sum();
            let expect = 0.5 * model.eps_ex * (1.0 - s) * (1.0 - s) * sum_l0sq;
            assert!(e.bend.abs() < 1e-12, "bend {}", e.bend);
            assert!(
                (e.stretch - expect).abs() <= 1e-12 * expect,
                "{} vs {expect}",
                e.stretch
            );
        }
    }

    #[test]
    fn bending_is_smooth_through_pi() {
        // One hinge folded from theta - theta0 slightly below pi to slightly above: the energy
        // 1 - cos(theta - theta0) must pass smoothly through its maximum 2 rho.
        let xi = [0.0, 0.0, 0.0];
        let xj = [1.0, 0.0, 0.0];
        let xk = [0.5, 1.0, 0.0];
        let at = |phi: f64| [0.5, -phi.cos(), -phi.sin()];
        let cs = |phi: f64| {
            let x: Vec<f64> = [xi, xj, xk, at(phi)].concat();
            hinge_cos_sin(&x, [0, 1, 2, 3])
        };
        // Rest: flat (theta0 = 0). Folding l around the edge by phi gives theta = phi.
        let mut last = None;
        for step in -20..=20 {
            let phi = std::f64::consts::PI + step as f64 * 1e-3;
            let (c, s) = cs(phi);
            let (en, _) = hinge_kernel([xi, xj, xk, at(phi)], 1.0, 0.0, 1.0);
            assert!((en - (1.0 - c)).abs() < 1e-12 && s.is_finite());
            assert!(
                (en - (1.0 - phi.cos())).abs() < 1e-12,
                "periodic continuation at {phi}"
            );
            if let Some(prev) = last {
                // |dE/dphi| = |sin(phi - pi)| <= 0.021 here: no jump larger than that slope allows.
                let d: f64 = en - prev;
                assert!(d.abs() <= 0.021e-3, "jump {d} at step {step}");
            }
            last = Some(en);
        }
        let (c, s) = cs(0.3);
        assert!((s.atan2(c) - 0.3).abs() < 1e-12, "convex fold is positive");
    }
}
