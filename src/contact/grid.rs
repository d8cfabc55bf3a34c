//! Broad phase: a hashed uniform grid of axis-aligned boxes, rebuilt from scratch at every
//! evaluation by a counting sort (two linear passes, no per-cell allocation).
//!
//! Every box is registered in each cell it overlaps. When the cells spanned by all boxes are
//! few (at most 8 per box, always the case for a shell), a cell's bucket is its linear index in
//! that range, so neighbouring cells are neighbours in memory; otherwise (a degenerate, very
//! spread-out shape) cell (i, j, k) maps to bucket hash(i, j, k) mod 2^m of a table with at
//! least two buckets per box, and collisions only add candidates that the box test removes. A query visits the cells of its own box; a pair (query, item) is reported only in the
//! cell that contains the lower corner of the intersection of the two boxes, so each
//! overlapping pair is reported exactly once without a hash set.

/// An axis-aligned box `[min, max]`.
pub(crate) type Aabb = [[f64; 3]; 2];

/// Do two closed boxes overlap?
#[cfg(test)]
#[inline(always)]
pub(crate) fn overlap(p: &Aabb, q: &Aabb) -> bool {
    p[0][0] <= q[1][0]
        && q[0][0] <= p[1][0]
        && p[0][1] <= q[1][1]
        && q[0][1] <= p[1][1]
        && p[0][2] <= q[1][2]
        && q[0][2] <= p[1][2]
}

/// The box of some points, inflated by `pad` on every side.
#[inline(always)]
pub(crate) fn bounding_box<const N: usize>(pts: [[f64; 3]; N], pad: f64) -> Aabb {
    let mut b = [[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]];
    for p in pts {
        for k in 0..3 {
            b[0][k] = b[0][k].min(p[k]);
            b[1][k] = b[1][k].max(p[k]);
        }
    }
    let [lo, hi] = &mut b;
    for (l, h) in lo.iter_mut().zip(hi.iter_mut()) {
        *l -= pad;
        *h += pad;
    }
    b
}

/// floor(v) as an integer, inline (the libm call is not: no SSE4.1 in the baseline target);
/// saturating for huge or NaN input.
#[inline(always)]
fn floor(v: f64) -> i64 {
    let t = v as i64;
    if (t as f64) > v {
        t - 1
    } else {
        t
    }
}

/// The neighbouring f32 of a finite `f` towards the sign of `dir` (`f32::next_up` and
/// `next_down` need Rust 1.86; the crate's MSRV is 1.85).
#[inline(always)]
fn next_toward(f: f32, dir: f32) -> f32 {
    if !f.is_finite() {
        return f;
    }
    if f == 0.0 {
        return f32::from_bits(1).copysign(dir);
    }
    let b = f.to_bits();
    if (f > 0.0) == (dir > 0.0) {
        f32::from_bits(b + 1)
    } else {
        f32::from_bits(b - 1)
    }
}

/// The largest f32 <= v.
#[inline(always)]
fn f32_down(v: f64) -> f32 {
    let f = v as f32;
    if (f as f64) <= v || f.is_nan() {
        f
    } else {
        next_toward(f, -1.0)
    }
}

/// The smallest f32 >= v.
#[inline(always)]
fn f32_up(v: f64) -> f32 {
    let f = v as f32;
    if (f as f64) >= v || f.is_nan() {
        f
    } else {
        next_toward(f, 1.0)
    }
}

/// One registration: the item and its box rounded outwards to f32, stored inline so that a
/// bucket is scanned sequentially (28 bytes per entry instead of an index into 48-byte boxes).
#[derive(Clone, Copy, Debug, Default)]
struct Entry {
    item: u32,
    lo: [f32; 3],
    hi: [f32; 3],
}

impl Entry {
    /// Closed overlap with `q`, without short-circuit branches (their outcome is random).
    #[inline(always)]
    fn overlaps(&self, q: &Aabb) -> bool {
        ((self.lo[0] as f64) <= q[1][0])
            & (q[0][0] <= (self.hi[0] as f64))
            & ((self.lo[1] as f64) <= q[1][1])
            & (q[0][1] <= (self.hi[1] as f64))
            & ((self.lo[2] as f64) <= q[1][2])
            & (q[0][2] <= (self.hi[2] as f64))
    }
}

/// Cells a box may cover, per box on average, before the cell size is doubled.
const MAX_CELLS_PER_BOX: usize = 64;

/// The grid. `boxes` is filled by the caller, then [`Grid::build`] sorts them into cells.
#[derive(Clone, Debug, Default)]
pub(crate) struct Grid {
    /// The boxes to register (item i has box `boxes[i]`).
    pub boxes: Vec<Aabb>,
    inv_h: f64,
    mask: u64,
    /// Dense layout: bucket = linear index of the cell in the box `origin + [0, dims)`
    /// (neighbouring cells are neighbours in memory). Otherwise hashed.
    dense: bool,
    origin: [i64; 3],
    dims: [i64; 3],
    /// Bucket b holds `entries[start[b]..start[b + 1]]`.
    start: Vec<u32>,
    entries: Vec<Entry>,
    /// (bucket, item) of every registration, reused between builds.
    staged: Vec<(u32, u32)>,
    /// Buckets of one box, for de-duplication.
    local: Vec<u32>,
    /// Outward-rounded f32 boxes.
    rounded: Vec<([f32; 3], [f32; 3])>,
}

impl Grid {
    /// Cell coordinates of a point.
    #[inline(always)]
    fn cell(&self, p: [f64; 3]) -> [i64; 3] {
        [
            floor(p[0] * self.inv_h),
            floor(p[1] * self.inv_h),
            floor(p[2] * self.inv_h),
        ]
    }

    /// Bucket of a cell (in dense mode the cell must lie inside the grid).
    #[inline(always)]
    fn bucket(&self, c: [i64; 3]) -> usize {
        if self.dense {
            let [i, j, k] = [
                c[0] - self.origin[0],
                c[1] - self.origin[1],
                c[2] - self.origin[2],
            ];
            return ((i * self.dims[1] + j) * self.dims[2] + k) as usize;
        }
        // Pack 21 bits per axis, then the splitmix64 finalizer.
        let m = (1u64 << 21) - 1;
        let mut h = (c[0] as u64 & m) | ((c[1] as u64 & m) << 21) | ((c[2] as u64 & m) << 42);
        h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        h ^= h >> 31;
        (h & self.mask) as usize
    }

    #[inline(always)]
    fn bucket_entries(&self, b: usize) -> &[Entry] {
        &self.entries[self.start[b] as usize..self.start[b + 1] as usize]
    }

    /// Sort the boxes into cells of edge `h` (doubled while the boxes would cover more than
    /// [`MAX_CELLS_PER_BOX`] cells each on average). Boxes must be finite.
    pub fn build(&mut self, h: f64) {
        let n = self.boxes.len();
        self.rounded.clear();
        self.rounded.extend(self.boxes.iter().map(|b| {
            (
                [f32_down(b[0][0]), f32_down(b[0][1]), f32_down(b[0][2])],
                [f32_up(b[1][0]), f32_up(b[1][1]), f32_up(b[1][2])],
            )
        }));
        let mut h = h;
        loop {
            let inv = 1.0 / h;
            let cover: f64 = self
                .rounded
                .iter()
                .map(|(lo, hi)| {
                    (0..3)
                        .map(|k| (floor(hi[k] as f64 * inv) - floor(lo[k] as f64 * inv) + 1) as f64)
                        .product::<f64>()
                })
                .sum();
            if cover <= (MAX_CELLS_PER_BOX * n.max(1)) as f64 {
                break;
            }
            h *= 2.0;
        }
        self.inv_h = 1.0 / h;
        // The cell range of all boxes: dense if it has few enough cells.
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for (rlo, rhi) in &self.rounded {
            let (a, b) = (self.cell(rlo.map(f64::from)), self.cell(rhi.map(f64::from)));
            for k in 0..3 {
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
        }
        let dims: [i64; 3] = std::array::from_fn(|k| (hi[k] - lo[k] + 1).max(1));
        let cells = dims.iter().map(|&d| d as f64).product::<f64>();
        self.dense = n > 0 && cells <= (8 * n).max(1 << 16) as f64;
        let table = if self.dense {
            self.origin = lo;
            self.dims = dims;
            cells as usize
        } else {
            (2 * n).max(64).next_power_of_two()
        };
        self.mask = table as u64 - 1;
        self.staged.clear();
        let mut local = std::mem::take(&mut self.local);
        for (item, (rlo, rhi)) in self.rounded.iter().enumerate() {
            let lo = self.cell(rlo.map(f64::from));
            let hi = self.cell(rhi.map(f64::from));
            local.clear();
            for i in lo[0]..=hi[0] {
                for j in lo[1]..=hi[1] {
                    for k in lo[2]..=hi[2] {
                        local.push(self.bucket([i, j, k]) as u32);
                    }
                }
            }
            if local.len() > 32 {
                local.sort_unstable();
                local.dedup();
            } else if local.len() > 1 {
                // Hash collisions within one box are rare: a quadratic check is cheaper than a sort.
                let mut m = 1;
                for r in 1..local.len() {
                    let b = local[r];
                    if !local[..m].contains(&b) {
                        local[m] = b;
                        m += 1;
                    }
                }
                local.truncate(m);
            }
            self.staged
                .extend(local.iter().map(|&bk| (bk, item as u32)));
        }
        self.local = local;
        self.start.clear();
        self.start.resize(table + 1, 0);
        for &(bk, _) in &self.staged {
            self.start[bk as usize + 1] += 1;
        }
        for b in 0..table {
            self.start[b + 1] += self.start[b];
        }
        self.entries.clear();
        self.entries.resize(self.staged.len(), Entry::default());
        // Fill from the back so that `start[b]` ends as the bucket's first index.
        let mut fill = self.start[1..].to_vec();
        for &(bk, item) in self.staged.iter().rev() {
            let f = &mut fill[bk as usize];
            *f -= 1;
            let (lo, hi) = self.rounded[item as usize];
            self.entries[*f as usize] = Entry { item, lo, hi };
        }
    }

    /// Call `f(item)` once for every registered box that contains the point `p`.
    #[inline(always)]
    pub fn for_each_containing(&self, p: [f64; 3], mut f: impl FnMut(u32)) {
        let q = [p, p];
        let c = self.cell(p);
        if self.dense
            && (0..3).any(|k| c[k] < self.origin[k] || c[k] >= self.origin[k] + self.dims[k])
        {
            return;
        }
        for e in self.bucket_entries(self.bucket(c)) {
            if e.overlaps(&q) {
                f(e.item);
            }
        }
    }

    /// Call `f(item)` once for every registered box overlapping `q`.
    #[inline]
    pub fn for_each_overlap(&self, q: &Aabb, f: impl FnMut(u32)) {
        self.for_each_overlap_after(q, None, f)
    }

    /// Call `f(item)` once for every registered box `item > after` (all if `None`)
    /// overlapping `q`.
    #[inline]
    pub fn for_each_overlap_after(&self, q: &Aabb, after: Option<u32>, f: impl FnMut(u32)) {
        self.for_each_overlap_where(q, after, |_| true, f)
    }

    /// [`Grid::for_each_overlap_after`] restricted to items for which `keep(item)` holds
    /// (tested before the de-duplication, so a cheap `keep` that rejects most items saves work).
    #[inline]
    pub fn for_each_overlap_where(
        &self,
        q: &Aabb,
        after: Option<u32>,
        keep: impl Fn(u32) -> bool,
        mut f: impl FnMut(u32),
    ) {
        let mut lo = self.cell(q[0]);
        let mut hi = self.cell(q[1]);
        if self.dense {
            // Cells outside the grid hold nothing.
            for k in 0..3 {
                lo[k] = lo[k].max(self.origin[k]);
                hi[k] = hi[k].min(self.origin[k] + self.dims[k] - 1);
                if lo[k] > hi[k] {
                    return;
                }
            }
        }
        let single = lo == hi;
        let after = after.map_or(-1, |a| a as i64);
        for i in lo[0]..=hi[0] {
            for j in lo[1]..=hi[1] {
                for k in lo[2]..=hi[2] {
                    for e in self.bucket_entries(self.bucket([i, j, k])) {
                        if !(((e.item as i64) > after) & e.overlaps(q)) || !keep(e.item) {
                            continue;
                        }
                        if !single {
                            let corner = [
                                q[0][0].max(e.lo[0] as f64),
                                q[0][1].max(e.lo[1] as f64),
                                q[0][2].max(e.lo[2] as f64),
                            ];
                            if self.cell(corner) != [i, j, k] {
                                continue;
                            }
                        }
                        f(e.item);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_overlapping_pair_once() {
        // Dense layout, then hashed (a far-away box makes the cell range huge).
        every_pair_once(false);
        every_pair_once(true);
    }

    fn every_pair_once(far: bool) {
        let mut rng = crate::rng::Rng::new(11);
        let mut g = Grid::default();
        for _ in 0..400 {
            let c: [f64; 3] = std::array::from_fn(|_| rng.range(-1.0, 1.0));
            let s = rng.range(0.0, 0.3);
            g.boxes.push(bounding_box([c], s));
        }
        // A degenerate (point) box and a long one.
        g.boxes.push(bounding_box([[0.1, 0.2, 0.3]], 0.0));
        g.boxes
            .push(bounding_box([[-1.0, 0.0, 0.0], [1.0, 0.1, 0.0]], 0.0));
        if far {
            g.boxes.push(bounding_box([[1e6, -1e6, 3e5]], 0.01));
        }
        g.build(0.1);
        assert_eq!(g.dense, !far);
        let n = g.boxes.len();
        let mut outside = Vec::new();
        g.for_each_overlap(&bounding_box([[50.0, 50.0, 50.0]], 1.0), |i| {
            outside.push(i)
        });
        assert!(outside.is_empty());
        for q in 0..n {
            let mut got = Vec::new();
            g.for_each_overlap(&g.boxes[q], |i| got.push(i as usize));
            got.sort_unstable();
            // The f32 rounding may only add pairs that touch within rounding.
            let expect: Vec<usize> = (0..n)
                .filter(|&i| overlap(&g.boxes[q], &g.boxes[i]))
                .collect();
            assert_eq!(got, expect, "query {q}");
            let mut after = Vec::new();
            g.for_each_overlap_after(&g.boxes[q], Some(q as u32), |i| after.push(i as usize));
            after.sort_unstable();
            let expect: Vec<usize> = expect.into_iter().filter(|&i| i > q).collect();
            assert_eq!(after, expect, "query {q} (after)");
        }
        let p = [0.1, 0.2, 0.3];
        let mut hit = Vec::new();
        g.for_each_containing(p, |i| hit.push(i));
        assert!(hit.contains(&(if far { n - 3 } else { n - 2 } as u32)));
        for i in hit {
            assert!(overlap(&g.boxes[i as usize], &[p, p]));
        }
    }

    #[test]
    fn f32_rounding_is_outward() {
        for v in [
            0.1,
            -0.1,
            1.0 / 3.0,
            -2.0 / 3.0,
            1e-30,
            -1e-46,
            0.0,
            12345.678,
        ] {
            let (lo, hi) = (f32_down(v), f32_up(v));
            assert!((lo as f64) <= v && (hi as f64) >= v, "{v}");
            // Tight: at most one f32 step apart.
            assert!(lo == hi || next_toward(lo, 1.0) == hi, "{v}: {lo} {hi}");
        }
        assert_eq!(next_toward(1.0, 1.0), 1.0 + f32::EPSILON);
        assert_eq!(next_toward(-1.0, 1.0), -1.0 + f32::EPSILON / 2.0);
        assert_eq!(next_toward(0.0, -1.0), -f32::from_bits(1));
    }
}
