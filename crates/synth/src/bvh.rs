//! A bounding volume hierarchy over [`Shape`]s: binned SAH build, stack traversal.
//!
//! Hand-written rather than the `bvh` crate because the renderer mixes three analytic
//! shape kinds in one tree and needs the closest hit with triangle barycentrics; `bvh`
//! returns candidate lists per ray (the caller then re-tests every candidate) and works in
//! its own nalgebra float types. A flat array of 32-byte nodes, children stored side by
//! side, near child first, is about 200 lines and what the renderer's speed rests on.

use crate::primitive::{Aabb, Ray, Shape, ShapeHit, V3};

/// A traversal stack of `(child, count, entry distance)`, reusable across rays.
#[derive(Debug, Clone, Default)]
pub struct TraversalStack(Vec<(u32, u32, f32)>);

/// Leaves hold at most this many primitives.
const MAX_LEAF: usize = 4;
/// Deepest level of the binary tree built (bounds the recursion of the build).
const MAX_DEPTH: usize = 60;
/// Number of SAH bins per axis.
const BINS: usize = 12;

/// A binary build node: `count == 0` -> inner node whose children are `first` and
/// `first + 1`; `count > 0` -> leaf holding primitives `first .. first + count`.
#[derive(Debug, Clone, Copy)]
struct Node {
    min: [f32; 3],
    first: u32,
    max: [f32; 3],
    count: u32,
}

/// A 4-wide node: the boxes of up to four children side by side (structure of arrays, so
/// one slab test covers all four with SSE), `count[k] == 0` -> child `k` is the node
/// `child[k]`; `count[k] > 0` -> a leaf of primitives `child[k] .. child[k] + count[k]`.
/// Unused slots have NaN boxes, which no ray enters.
#[derive(Debug, Clone, Copy)]
#[repr(C, align(64))]
struct Node4 {
    min: [[f32; 4]; 3],
    max: [[f32; 4]; 3],
    child: [u32; 4],
    count: [u32; 4],
}

/// The closest hit: which primitive (index into the slice given to [`Bvh::build`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BvhHit {
    pub prim: u32,
    pub hit: ShapeHit,
}

/// The hierarchy; it owns a copy of the shapes in traversal order.
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node4>,
    /// Shapes in BVH order.
    shapes: Vec<Shape>,
    /// `order[i]` = index in the caller's slice of `shapes[i]`.
    order: Vec<u32>,
    /// The inverse permutation: `position[order[i]] = i`.
    position: Vec<u32>,
    /// The root: a node (`root_count == 0`) or a single leaf.
    root: u32,
    root_count: u32,
    bounds: Aabb,
}

impl Bvh {
    /// Builds over `shapes` (any number, including none): binned-SAH binary tree, then
    /// collapsed to 4-wide nodes.
    pub fn build(shapes: &[Shape]) -> Bvh {
        let boxes: Vec<Aabb> = shapes.iter().map(Shape::aabb).collect();
        let centres: Vec<V3> = boxes.iter().map(Aabb::centre).collect();
        let mut order: Vec<u32> = (0..shapes.len() as u32).collect();
        let mut bin = Vec::with_capacity(2 * shapes.len().max(1));
        bin.push(Node {
            min: [f32::INFINITY; 3],
            first: 0,
            max: [f32::NEG_INFINITY; 3],
            count: 0,
        });
        if !shapes.is_empty() {
            build_node(&mut bin, 0, &mut order, 0, 0, &boxes, &centres);
        }
        let mut nodes = Vec::with_capacity(bin.len() / 2 + 1);
        let (root, root_count) = if shapes.is_empty() {
            (0, 0)
        } else if bin[0].count > 0 {
            (bin[0].first, bin[0].count)
        } else {
            (collapse(&bin, 0, &mut nodes), 0)
        };
        let bounds = if shapes.is_empty() {
            Aabb::EMPTY
        } else {
            Aabb {
                min: bin[0].min.into(),
                max: bin[0].max.into(),
            }
        };
        let shapes = order.iter().map(|&i| shapes[i as usize]).collect();
        let mut position = vec![0u32; order.len()];
        for (i, &o) in order.iter().enumerate() {
            position[o as usize] = i as u32;
        }
        Bvh {
            nodes,
            shapes,
            order,
            position,
            root,
            root_count,
            bounds,
        }
    }

    /// Number of primitives.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// The nearest hit with `t` in `(t_min, t_max)`. `hint`: a primitive (caller's index)
    /// likely to be hit, tested first so that its distance prunes the traversal (the
    /// renderer passes the previous pixel's primitive).
    pub fn intersect(
        &self,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        hint: Option<u32>,
    ) -> Option<BvhHit> {
        self.intersect_with(&mut TraversalStack::default(), ray, t_min, t_max, hint)
    }

    /// [`Bvh::intersect`] with a caller-owned stack (reused across the rays of a row: a
    /// fresh zeroed stack per ray cost 6 % of the render).
    #[inline]
    pub fn intersect_with(
        &self,
        stack: &mut TraversalStack,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
        hint: Option<u32>,
    ) -> Option<BvhHit> {
        if self.shapes.is_empty() {
            return None;
        }
        let mut best: Option<BvhHit> = None;
        let mut t_best = t_max;
        if let Some(h) = hint
            && let Some(pos) = self.position_of(h)
            && let Some(hit) = self.shapes[pos].intersect(ray, t_min, t_best)
        {
            t_best = hit.t;
            best = Some(BvhHit { prim: h, hit });
        }
        if slab_box(&self.bounds, ray, t_best).is_none() {
            return best;
        }
        let stack = &mut stack.0;
        stack.clear();
        stack.push((self.root, self.root_count, 0.0));
        while let Some((child, count, t_enter)) = stack.pop() {
            if t_enter > t_best {
                continue;
            }
            if count > 0 {
                for i in child as usize..(child + count) as usize {
                    if let Some(hit) = self.shapes[i].intersect(ray, t_min, t_best) {
                        t_best = hit.t;
                        best = Some(BvhHit {
                            prim: self.order[i],
                            hit,
                        });
                    }
                }
                continue;
            }
            let node = &self.nodes[child as usize];
            let t = slab4(node, ray, t_best);
            push_sorted(node, &t, stack);
        }
        best
    }

    /// True when anything is hit with `t` in `(t_min, t_max)` (shadow rays: any hit ends
    /// the walk).
    pub fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool {
        self.occluded_with(&mut TraversalStack::default(), ray, t_min, t_max)
    }

    /// [`Bvh::occluded`] with a caller-owned stack.
    pub fn occluded_with(
        &self,
        stack: &mut TraversalStack,
        ray: &Ray,
        t_min: f32,
        t_max: f32,
    ) -> bool {
        if self.shapes.is_empty() || slab_box(&self.bounds, ray, t_max).is_none() {
            return false;
        }
        let stack = &mut stack.0;
        stack.clear();
        stack.push((self.root, self.root_count, 0.0));
        while let Some((child, count, _)) = stack.pop() {
            if count > 0 {
                if self.shapes[child as usize..(child + count) as usize]
                    .iter()
                    .any(|s| s.intersect(ray, t_min, t_max).is_some())
                {
                    return true;
                }
                continue;
            }
            let node = &self.nodes[child as usize];
            let t = slab4(node, ray, t_max);
            for (k, &tk) in t.iter().enumerate() {
                if tk < f32::INFINITY {
                    stack.push((node.child[k], node.count[k], tk));
                }
            }
        }
        false
    }

    /// Diagnostics: `(nodes visited, primitives tested)` by a closest-hit query.
    pub fn traversal_cost(&self, ray: &Ray, t_min: f32, t_max: f32) -> (u32, u32) {
        let (mut nodes, mut prims) = (0u32, 0u32);
        if self.shapes.is_empty() {
            return (0, 0);
        }
        let mut t_best = t_max;
        let mut stack = vec![(self.root, self.root_count, 0.0)];
        while let Some((child, count, t_enter)) = stack.pop() {
            if t_enter > t_best {
                continue;
            }
            if count > 0 {
                for i in child as usize..(child + count) as usize {
                    prims += 1;
                    if let Some(h) = self.shapes[i].intersect(ray, t_min, t_best) {
                        t_best = h.t;
                    }
                }
                continue;
            }
            nodes += 1;
            let node = &self.nodes[child as usize];
            let t = slab4(node, ray, t_best);
            push_sorted(node, &t, &mut stack);
        }
        (nodes, prims)
    }

    /// Number of 4-wide nodes and the depth of the deepest leaf.
    pub fn shape_stats(&self) -> (usize, usize) {
        fn depth(b: &Bvh, n: usize) -> usize {
            let node = &b.nodes[n];
            1 + (0..4)
                .filter(|&k| node.count[k] == 0 && node.min[0][k] <= node.max[0][k])
                .map(|k| depth(b, node.child[k] as usize))
                .max()
                .unwrap_or(0)
        }
        if self.nodes.is_empty() {
            return (0, usize::from(!self.shapes.is_empty()));
        }
        (self.nodes.len(), depth(self, self.root as usize))
    }

    /// The shape with the caller's index `prim`.
    pub fn shape(&self, prim: u32) -> Option<&Shape> {
        self.position_of(prim).map(|p| &self.shapes[p])
    }

    fn position_of(&self, prim: u32) -> Option<usize> {
        self.position.get(prim as usize).map(|&p| p as usize)
    }
}

/// Pushes the children hit (`t[k]` finite) far-to-near, so the nearest is popped first.
#[inline(always)]
fn push_sorted(node: &Node4, t: &[f32; 4], stack: &mut Vec<(u32, u32, f32)>) {
    let mut idx = [0usize; 4];
    let mut n = 0;
    for k in 0..4 {
        if t[k] < f32::INFINITY {
            // Insertion into `idx[..n]`, descending by distance.
            let mut j = n;
            while j > 0 && t[idx[j - 1]] < t[k] {
                idx[j] = idx[j - 1];
                j -= 1;
            }
            idx[j] = k;
            n += 1;
        }
    }
    for &k in &idx[..n] {
        stack.push((node.child[k], node.count[k], t[k]));
    }
}

/// Collapses the binary subtree at `bin[i]` (an inner node) into 4-wide nodes; returns the
/// index of its 4-wide node.
fn collapse(bin: &[Node], i: usize, out: &mut Vec<Node4>) -> u32 {
    // Open the children with the largest surface area until there are four.
    let mut kids: Vec<usize> = vec![bin[i].first as usize, bin[i].first as usize + 1];
    while kids.len() < 4 {
        let area = |n: &Node| {
            Aabb {
                min: n.min.into(),
                max: n.max.into(),
            }
            .area()
        };
        let pick = kids
            .iter()
            .enumerate()
            .filter(|(_, k)| bin[**k].count == 0)
            .max_by(|a, b| area(&bin[*a.1]).total_cmp(&area(&bin[*b.1])))
            .map(|(j, _)| j);
        let Some(j) = pick else { break };
        let k = kids.swap_remove(j);
        kids.push(bin[k].first as usize);
        kids.push(bin[k].first as usize + 1);
    }
    let me = out.len();
    // Unused slots: NaN boxes. Every slab distance is then NaN, and the comparisons in
    // `slab4` reject NaN (an inverted +-inf box would not be rejected: its slabs are
    // -inf..+inf on every axis).
    out.push(Node4 {
        min: [[f32::NAN; 4]; 3],
        max: [[f32::NAN; 4]; 3],
        child: [0; 4],
        count: [0; 4],
    });
    for (slot, &k) in kids.iter().enumerate() {
        let n = bin[k];
        let child = if n.count > 0 {
            n.first
        } else {
            collapse(bin, k, out)
        };
        let node = &mut out[me];
        for a in 0..3 {
            node.min[a][slot] = n.min[a];
            node.max[a][slot] = n.max[a];
        }
        node.child[slot] = child;
        node.count[slot] = n.count;
    }
    me as u32
}

/// `min` / `max` without IEEE NaN handling: compiles to one `minss` / `maxss` (the NaN
/// rules of `f32::min` cost a compare-and-blend per call, a third of the traversal time).
/// A NaN slab distance (ray parallel to a face *and* starting exactly on it) is ignored.
#[inline(always)]
fn fmin(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}
#[inline(always)]
fn fmax(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// Entry distance of the ray into the box if it enters before `t_max`.
#[inline(always)]
fn slab_box(b: &Aabb, ray: &Ray, t_max: f32) -> Option<f32> {
    let tx1 = (b.min.x - ray.origin.x) * ray.inv_dir.x;
    let tx2 = (b.max.x - ray.origin.x) * ray.inv_dir.x;
    let ty1 = (b.min.y - ray.origin.y) * ray.inv_dir.y;
    let ty2 = (b.max.y - ray.origin.y) * ray.inv_dir.y;
    let tz1 = (b.min.z - ray.origin.z) * ray.inv_dir.z;
    let tz2 = (b.max.z - ray.origin.z) * ray.inv_dir.z;
    let t_enter = fmax(
        fmax(fmax(fmin(tx1, tx2), fmin(ty1, ty2)), fmin(tz1, tz2)),
        0.0,
    );
    let t_exit = fmin(
        fmin(fmin(fmax(tx1, tx2), fmax(ty1, ty2)), fmax(tz1, tz2)),
        t_max,
    );
    (t_enter <= t_exit).then_some(t_enter)
}

/// Entry distances into the four child boxes (`INFINITY` = missed or beyond `t_max`),
/// written as plain loops over `[f32; 4]` so that LLVM emits packed SSE.
#[inline(always)]
fn slab4(node: &Node4, ray: &Ray, t_max: f32) -> [f32; 4] {
    let o = [ray.origin.x, ray.origin.y, ray.origin.z];
    let inv = [ray.inv_dir.x, ray.inv_dir.y, ray.inv_dir.z];
    let mut t_enter = [0.0f32; 4];
    let mut t_exit = [t_max; 4];
    for a in 0..3 {
        for k in 0..4 {
            let t1 = (node.min[a][k] - o[a]) * inv[a];
            let t2 = (node.max[a][k] - o[a]) * inv[a];
            t_enter[k] = fmax(t_enter[k], fmin(t1, t2));
            t_exit[k] = fmin(t_exit[k], fmax(t1, t2));
        }
    }
    let mut out = [f32::INFINITY; 4];
    for k in 0..4 {
        out[k] = if t_enter[k] <= t_exit[k] {
            t_enter[k]
        } else {
            f32::INFINITY
        };
    }
    out
}

/// Builds the subtree of `nodes[index]` over `order[..]` (a sub-slice starting at `offset`
/// in the full order).
fn build_node(
    nodes: &mut Vec<Node>,
    index: usize,
    order: &mut [u32],
    offset: usize,
    depth: usize,
    boxes: &[Aabb],
    centres: &[V3],
) {
    let bounds = order
        .iter()
        .fold(Aabb::EMPTY, |b, &i| b.union(&boxes[i as usize]));
    let n = order.len();
    let set_leaf = move |nodes: &mut Vec<Node>| {
        nodes[index] = Node {
            min: bounds.min.into(),
            first: offset as u32,
            max: bounds.max.into(),
            count: n as u32,
        };
    };
    // The traversal stack holds 64 entries: never build deeper than that.
    if order.len() <= MAX_LEAF || depth >= MAX_DEPTH {
        set_leaf(nodes);
        return;
    }
    let cbounds = order
        .iter()
        .fold(Aabb::EMPTY, |b, &i| b.grow(&centres[i as usize]));
    let Some((axis, split)) = best_split(order, boxes, centres, &cbounds, bounds.area()) else {
        set_leaf(nodes);
        return;
    };
    // Partition by bin index (the same arithmetic as `best_split`).
    let lo = cbounds.min[axis];
    let scale = BINS as f32 / (cbounds.max[axis] - lo);
    let bin_of = |i: u32| (((centres[i as usize][axis] - lo) * scale) as usize).min(BINS - 1);
    let mut mid = 0;
    for k in 0..order.len() {
        if bin_of(order[k]) < split {
            order.swap(k, mid);
            mid += 1;
        }
    }
    if mid == 0 || mid == order.len() {
        set_leaf(nodes);
        return;
    }
    let left = nodes.len();
    nodes.push(Node {
        min: [0.0; 3],
        first: 0,
        max: [0.0; 3],
        count: 0,
    });
    nodes.push(nodes[left]);
    nodes[index] = Node {
        min: bounds.min.into(),
        first: left as u32,
        max: bounds.max.into(),
        count: 0,
    };
    let (lo_part, hi_part) = order.split_at_mut(mid);
    build_node(nodes, left, lo_part, offset, depth + 1, boxes, centres);
    build_node(
        nodes,
        left + 1,
        hi_part,
        offset + mid,
        depth + 1,
        boxes,
        centres,
    );
}

/// Binned surface-area heuristic: `(axis, first bin of the right side)` of the cheapest
/// split, or `None` when no split beats a leaf.
#[allow(clippy::needless_range_loop)] // `axis` indexes vectors and boxes alike
fn best_split(
    order: &[u32],
    boxes: &[Aabb],
    centres: &[V3],
    cbounds: &Aabb,
    parent_area: f32,
) -> Option<(usize, usize)> {
    let mut best: Option<(f32, usize, usize)> = None;
    for axis in 0..3 {
        let lo = cbounds.min[axis];
        let extent = cbounds.max[axis] - lo;
        if extent.is_nan() || extent <= 1e-9 {
            continue;
        }
        let scale = BINS as f32 / extent;
        let mut bin_box = [Aabb::EMPTY; BINS];
        let mut bin_count = [0usize; BINS];
        for &i in order {
            let b = (((centres[i as usize][axis] - lo) * scale) as usize).min(BINS - 1);
            bin_box[b] = bin_box[b].union(&boxes[i as usize]);
            bin_count[b] += 1;
        }
        // Sweep from the right to get the right-side areas and counts per split.
        let mut right_area = [0.0f32; BINS];
        let mut right_count = [0usize; BINS];
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for b in (1..BINS).rev() {
            acc = acc.union(&bin_box[b]);
            cnt += bin_count[b];
            right_area[b] = acc.area();
            right_count[b] = cnt;
        }
        let (mut acc, mut cnt) = (Aabb::EMPTY, 0);
        for split in 1..BINS {
            acc = acc.union(&bin_box[split - 1]);
            cnt += bin_count[split - 1];
            if cnt == 0 || right_count[split] == 0 {
                continue;
            }
            let cost = acc.area() * cnt as f32 + right_area[split] * right_count[split] as f32;
            if best.is_none_or(|(c, _, _)| cost < c) {
                best = Some((cost, axis, split));
            }
        }
    }
    let (cost, axis, split) = best?;
    // Leaf cost: one intersection per primitive, traversal cost ~1 (relative units).
    let leaf_cost = order.len() as f32;
    let split_cost = 1.0 + cost / parent_area.max(1e-20);
    (split_cost < leaf_cost || order.len() > 4 * MAX_LEAF).then_some((axis, split))
}
