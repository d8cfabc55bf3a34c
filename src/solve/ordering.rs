//! Fill-reducing orderings of the shell's Hessian, computed on its vertex graph (vertex u and
//! v coupled when they share an edge or are the two tips of a hinge).
//!
//! [`nested_dissection`] orders by recursive level-structure bisection: a breadth-first search
//! from a pseudo-peripheral vertex splits a piece of the surface into rings, the ring that
//! halves the piece is its separator (numbered last), and both halves are dissected in turn.
//! On a closed triangulated surface such rings are short (a few hundred vertices at
//! (R0/a)^2 = 592.4), so the dense blocks of the factor stay small; the factor is then
//! computed on the 3 x 3 vertex blocks in that order.

/// A vertex order (position -> vertex) of the graph `nbr[ptr[v]..ptr[v + 1]]` (self-loops are
/// ignored) by nested dissection, with pieces of at most `leaf` vertices numbered in search
/// order. Deterministic.
pub fn nested_dissection(ptr: &[u32], nbr: &[u32], leaf: usize) -> Vec<u32> {
    let nv = ptr.len() - 1;
    let mut d = Dissection {
        ptr,
        nbr,
        leaf: leaf.max(1),
        mark: vec![0; nv],
        stamp: 0,
        level: vec![0; nv],
        order: Vec::with_capacity(nv),
    };
    d.dissect((0..nv as u32).collect());
    debug_assert_eq!(d.order.len(), nv);
    d.order
}

struct Dissection<'a> {
    ptr: &'a [u32],
    nbr: &'a [u32],
    leaf: usize,
    /// `mark[v] == stamp` while v belongs to the piece being searched.
    mark: Vec<u32>,
    stamp: u32,
    /// Breadth-first level of each vertex in the last search (valid within the piece).
    level: Vec<u32>,
    order: Vec<u32>,
}

impl Dissection<'_> {
    fn neighbours(&self, v: u32) -> &[u32] {
        &self.nbr[self.ptr[v as usize] as usize..self.ptr[v as usize + 1] as usize]
    }

    /// Mark `piece` as the current one (a fresh stamp; `stamp + 1` marks visited vertices).
    fn enter(&mut self, piece: &[u32]) {
        self.stamp += 2;
        for &v in piece {
            self.mark[v as usize] = self.stamp;
        }
    }

    /// Breadth-first search of the current piece from `root`: the visited vertices in order
    /// (levels in `self.level`). Leaves the visited vertices unmarked.
    fn search(&mut self, root: u32) -> Vec<u32> {
        let visited = self.stamp + 1;
        let mut queue = vec![root];
        self.mark[root as usize] = visited;
        self.level[root as usize] = 0;
        let mut head = 0;
        while head < queue.len() {
            let v = queue[head];
            head += 1;
            for k in self.ptr[v as usize]..self.ptr[v as usize + 1] {
                let u = self.nbr[k as usize];
                if self.mark[u as usize] == self.stamp {
                    self.mark[u as usize] = visited;
                    self.level[u as usize] = self.level[v as usize] + 1;
                    queue.push(u);
                }
            }
        }
        queue
    }

    fn dissect(&mut self, piece: Vec<u32>) {
        if piece.len() <= self.leaf {
            self.order.extend_from_slice(&piece);
            return;
        }
        match self.split(&piece) {
            Split::Components(first, rest) => {
                self.dissect(first);
                self.dissect(rest);
            }
            Split::Separated {
                lower,
                upper,
                separator,
            } => {
                self.dissect(lower);
                self.dissect(upper);
                self.order.extend_from_slice(&separator);
            }
            Split::Compact(levels) => self.order.extend_from_slice(&levels),
        }
    }

    /// One bisection step of a connected piece, or its split into components.
    fn split(&mut self, piece: &[u32]) -> Split {
        self.enter(piece);
        let first = self.search(piece[0]);
        if first.len() < piece.len() {
            let visited = self.stamp + 1;
            let rest = piece
                .iter()
                .copied()
                .filter(|&v| self.mark[v as usize] != visited)
                .collect();
            return Split::Components(first, rest);
        }
        // Pseudo-peripheral root: restart from a least-connected vertex of the deepest level
        // while the depth grows (at most a few times).
        let mut levels = first;
        for _ in 0..4 {
            let depth = self.level[*levels.last().unwrap() as usize];
            let candidate = *levels
                .iter()
                .filter(|&&v| self.level[v as usize] == depth)
                .min_by_key(|&&v| (self.neighbours(v).len(), v))
                .unwrap();
            self.enter(piece);
            levels = self.search(candidate);
            if self.level[*levels.last().unwrap() as usize] <= depth {
                break;
            }
        }
        // The level holding the median vertex is the separator.
        let m = self.level[levels[levels.len() / 2] as usize];
        let depth = self.level[*levels.last().unwrap() as usize];
        if m == 0 || m >= depth {
            // Too compact to split by levels (every vertex next to the root or the far end).
            return Split::Compact(levels);
        }
        let visited = self.stamp + 1;
        let (mut lower, mut upper, mut separator) = (Vec::new(), Vec::new(), Vec::new());
        for &v in &levels {
            let l = self.level[v as usize];
            if l < m {
                lower.push(v);
            } else if l > m {
                upper.push(v);
            } else if self
                .neighbours(v)
                .iter()
                .any(|&u| self.mark[u as usize] == visited && self.level[u as usize] == m + 1)
            {
                // Only ring vertices that touch the far side separate; the others join the
                // near side.
                separator.push(v);
            } else {
                lower.push(v);
            }
        }
        Split::Separated {
            lower,
            upper,
            separator,
        }
    }
}

/// Outcome of [`Dissection::split`].
enum Split {
    /// The first connected component, and the remaining vertices.
    Components(Vec<u32>, Vec<u32>),
    /// Two sides with no edge between them, and the separator.
    Separated {
        lower: Vec<u32>,
        upper: Vec<u32>,
        separator: Vec<u32>,
    },
    /// Not splittable by levels; the piece in search order.
    Compact(Vec<u32>),
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::testutil::sphere_with_topology;
    use crate::model::{Material, Model};

    fn sphere_graph(level: usize) -> (Vec<u32>, Vec<u32>) {
        let (m, t) = sphere_with_topology(level);
        let material = Material {
            gamma: 1000.0,
            f: 0.1,
        };
        let h = Model::new(&m, &t, material).unwrap().hessian_pattern();
        let (ptr, nbr) = h.vertex_graph();
        (ptr.to_vec(), nbr.to_vec())
    }

    fn assert_permutation(order: &[u32], nv: usize) {
        let mut seen = vec![false; nv];
        for &v in order {
            assert!(!seen[v as usize], "vertex {v} numbered twice");
            seen[v as usize] = true;
        }
        assert_eq!(order.len(), nv, "not every vertex numbered");
    }

    #[test]
    fn the_first_cut_of_a_sphere_is_a_short_balanced_ring() {
        let (ptr, nbr) = sphere_graph(4);
        let nv = ptr.len() - 1;
        let mut d = Dissection {
            ptr: &ptr,
            nbr: &nbr,
            leaf: 8,
            mark: vec![0; nv],
            stamp: 0,
            level: vec![0; nv],
            order: Vec::new(),
        };
        let all: Vec<u32> = (0..nv as u32).collect();
        let Split::Separated {
            lower,
            upper,
            separator,
        } = d.split(&all)
        else {
            panic!("a sphere is connected and splittable");
        };
        assert_eq!(lower.len() + upper.len() + separator.len(), nv);
        let mut side = vec![0u8; nv];
        for &v in &lower {
            side[v as usize] = 1;
        }
        for &v in &upper {
            side[v as usize] = 2;
        }
        for &v in &lower {
            let nb = &nbr[ptr[v as usize] as usize..ptr[v as usize + 1] as usize];
            assert!(
                nb.iter().all(|&u| side[u as usize] != 2),
                "vertex {v} of one side touches the other"
            );
        }
        let (small, large) = (lower.len().min(upper.len()), lower.len().max(upper.len()));
        assert!(2 * small > large, "unbalanced cut: {small} against {large}");
        // A great circle two rows wide (a hinge couples vertices two rows apart): about
        // 2 * 2 pi sqrt(nv / (4 pi)) = sqrt(4 pi nv) vertices; allow half as much again.
        let ring = (4.0 * std::f64::consts::PI * nv as f64).sqrt();
        assert!(
            (separator.len() as f64) < 1.5 * ring,
            "separator of {} out of {nv} vertices (a ring is about {ring:.0})",
            separator.len()
        );
    }

    #[test]
    fn every_vertex_is_numbered_once_also_for_disconnected_graphs() {
        let (ptr, nbr) = sphere_graph(2);
        let nv = ptr.len() - 1;
        assert_permutation(&nested_dissection(&ptr, &nbr, 8), nv);
        // Two copies of the sphere side by side and three isolated vertices.
        let mut ptr2 = ptr.clone();
        let mut nbr2 = nbr.clone();
        let shift = nbr.len() as u32;
        ptr2.extend(ptr[1..].iter().map(|&p| p + shift));
        nbr2.extend(nbr.iter().map(|&u| u + nv as u32));
        for k in 0..3u32 {
            ptr2.push(nbr2.len() as u32 + 1);
            nbr2.push(2 * nv as u32 + k);
        }
        assert_permutation(&nested_dissection(&ptr2, &nbr2, 8), 2 * nv + 3);
        assert_permutation(&nested_dissection(&ptr2, &nbr2, 1), 2 * nv + 3);
    }
}
