//! The Newton matrix in 3x3 blocks, and its two solvers: faer's sparse Cholesky (pattern and
//! symbolic factorisation made once, numeric factorisation per Newton iteration, no
//! allocation per step) and faer's preconditioned conjugate gradients (block-Jacobi).

use std::collections::HashMap;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::cholesky::llt::factor::LltRegularization;
use faer::matrix_free::conjugate_gradient::{
    CgParams, conjugate_gradient, conjugate_gradient_scratch,
};
use faer::matrix_free::{LinOp, Precond};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, MatRef, Par, Side};

use crate::math::{Mat3, Real, Vec3};

/// Marks a particle that is not an unknown (pinned) or a spring without a block.
pub(crate) const NONE: usize = usize::MAX;

/// A symmetric matrix over the free particles, stored as 3x3 blocks: one diagonal block per
/// free particle and the lower off-diagonal blocks of the coupling graph.
#[derive(Debug, Clone)]
pub(crate) struct BlockMatrix {
    /// Free index of each particle, or [`NONE`] if pinned.
    pub free_index: Vec<usize>,
    /// Particle of each free index.
    pub free_particles: Vec<usize>,
    /// Diagonal blocks, one per free particle.
    pub diag: Vec<Mat3>,
    /// Lower off-diagonal blocks `A_IJ`, `I > J` (free indices).
    pub off: Vec<Mat3>,
    /// `(I, J)` of each off-diagonal block.
    pub off_rc: Vec<(usize, usize)>,
    /// Off-diagonal block of each spring, or [`NONE`] when an endpoint is pinned.
    pub spring_block: Vec<usize>,
    /// Off-diagonal block of each pair of free particles a user force couples.
    pub pair_block: HashMap<(usize, usize), usize>,
}

impl BlockMatrix {
    /// The block pattern of a Newton matrix over the particles with inverse masses
    /// `inverse_masses` (those with 0 are not unknowns), with one block per spring of
    /// `springs` (endpoint pairs) and one per pair within each group of `dense` (the particles
    /// a user force couples).
    pub fn new<'a>(
        inverse_masses: &[Real],
        springs: impl IntoIterator<Item = (usize, usize)>,
        dense: impl IntoIterator<Item = &'a [usize]>,
    ) -> Self {
        let mut free_index = vec![NONE; inverse_masses.len()];
        let mut free_particles = Vec::new();
        for (i, &w) in inverse_masses.iter().enumerate() {
            if w > 0.0 {
                free_index[i] = free_particles.len();
                free_particles.push(i);
            }
        }
        let mut pair_block: HashMap<(usize, usize), usize> = HashMap::new();
        let mut off_rc = Vec::new();
        let mut block = |p: usize, q: usize, off_rc: &mut Vec<(usize, usize)>| -> usize {
            let (fp, fq) = (free_index[p], free_index[q]);
            if fp == NONE || fq == NONE || fp == fq {
                return NONE;
            }
            let key = (fp.max(fq), fp.min(fq));
            *pair_block.entry(key).or_insert_with(|| {
                off_rc.push(key);
                off_rc.len() - 1
            })
        };
        let spring_block = springs
            .into_iter()
            .map(|(a, b)| block(a, b, &mut off_rc))
            .collect();
        for particles in dense {
            for &p in particles {
                for &q in particles {
                    block(p, q, &mut off_rc);
                }
            }
        }
        let n_free = free_particles.len();
        BlockMatrix {
            free_index,
            free_particles,
            diag: vec![Mat3::zeros(); n_free],
            off: vec![Mat3::zeros(); off_rc.len()],
            off_rc,
            spring_block,
            pair_block,
        }
    }

    /// Number of free particles (block rows).
    pub fn block_count(&self) -> usize {
        self.diag.len()
    }

    /// Whether the matrix is block diagonal.
    pub fn is_block_diagonal(&self) -> bool {
        self.off.is_empty()
    }

    /// Whether some diagonal block has an eigenvalue below `-1e-9` times its trace, which
    /// makes the matrix indefinite (a diagonal block is a principal submatrix) by far more
    /// than a Cholesky factorisation's rounding could hide: one 3x3 factorisation per block,
    /// against a sparse factorisation that would fail.
    pub fn has_indefinite_diagonal(&self) -> bool {
        /// The shift, relative to the block's trace, below which an eigenvalue counts.
        const SLACK: Real = 1e-9;
        self.diag.iter().any(|d| {
            let shift = SLACK * d.trace().abs();
            (d + Mat3::identity() * shift).cholesky().is_none()
        })
    }

    /// The three entries of `v` (a vector of `3 * block_count()` entries) that belong to
    /// `particle`, or zero if it is pinned.
    #[inline]
    pub fn entries_of(&self, v: &[Real], particle: usize) -> Vec3 {
        match self.free_index[particle] {
            NONE => Vec3::zeros(),
            k => Vec3::new(v[3 * k], v[3 * k + 1], v[3 * k + 2]),
        }
    }

    /// `out = A x` for vectors of `3 * block_count()` entries.
    pub fn mul(&self, x: &[Real], out: &mut [Real]) {
        let block = |v: &[Real], i: usize| Vec3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]);
        for (i, d) in self.diag.iter().enumerate() {
            out[3 * i..3 * i + 3].copy_from_slice((d * block(x, i)).as_slice());
        }
        for (b, &(i, j)) in self.off.iter().zip(&self.off_rc) {
            let yi = b * block(x, j);
            let yj = b.transpose() * block(x, i);
            for c in 0..3 {
                out[3 * i + c] += yi[c];
                out[3 * j + c] += yj[c];
            }
        }
    }

    /// Block of the pair of free indices `(i, j)`, `i != j`, with whether it is stored
    /// transposed (`i < j`).
    pub fn pair(&self, i: usize, j: usize) -> Option<(usize, bool)> {
        self.pair_block
            .get(&(i.max(j), i.min(j)))
            .map(|&b| (b, i < j))
    }
}

/// Sparse Cholesky of a [`BlockMatrix`] with faer: the compressed-column pattern (lower
/// triangle) and the symbolic factorisation are made once; [`Cholesky::factorize`] scatters
/// the blocks into it and refactorises numerically, reusing every buffer.
///
/// **Mixed precision** ([`LinearSolver::MixedPrecisionCholesky`](crate::LinearSolver)). The
/// factorisation is made in single precision: it takes about two thirds of the
/// double-precision time, and each solve with it moves half the bytes (`benches/README.md`,
/// issue 12). A solve ([`Cholesky::solve_in_place`]) refines the single-precision solution in
/// double precision (iterative refinement: the residual of the matrix as given, in `f64`,
/// solved again with the factor) to [`REFINED`]; a preconditioner
/// ([`Cholesky::precondition_in_place`]) is one solve with the factor. A matrix positive
/// definite by construction that does not factorise in single precision is factorised in
/// double; where a refinement stalls (a condition near `1 / f32::EPSILON`) the matrix is
/// factorised again in double precision. Either way the solver keeps double precision for
/// the rest of the Newton solve ([`Cholesky::restart`] starts the next in single precision):
/// a scene's conditioning is mostly its stiffnesses, masses and step, so its next
/// matrices would fail likewise (on cloth-100 at k = 1e7, with every direction refined,
/// trying each matrix in single precision again took 146 s per step against 62 s in double
/// precision alone, `benches/README.md`). Before a matrix or a right-hand side is rounded to
/// single precision it is scaled by powers of two, the matrix to a diagonal near 1
/// ([`Cholesky::scale_matrix_to_single`]), so that single precision's range holds it whatever the
/// scene's units.
pub(crate) struct Cholesky {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<Real>,
    /// `values` in single precision, for the single-precision factorisation.
    values32: Vec<f32>,
    /// Rank of each off-diagonal block among the off-diagonal blocks of its block column.
    off_rank: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
    /// The single-precision factor.
    factor32: Vec<f32>,
    /// The double-precision factor (in mixed precision, for the matrices single precision
    /// does not resolve; made with the rest, so that no step allocates).
    factor: Vec<Real>,
    /// Which factor holds the last factorisation.
    held: Precision,
    /// Whether factorisations are tried in single precision first.
    single: bool,
    /// Whether this is a mixed-precision solver (`single` at the start of each solve).
    mixed: bool,
    /// The powers of two that scale the matrix's rows and columns to a diagonal between 1
    /// and 4 before its single-precision factorisation (see [`Cholesky::factorize`]).
    scale: Vec<Real>,
    /// The refinement's right-hand side and residual, and the single-precision solve's
    /// vector.
    b: Vec<Real>,
    r: Vec<Real>,
    z32: Vec<f32>,
    mem: MemBuffer,
}

/// The precision of a factor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Precision {
    Single,
    Double,
}

/// The relative size, in the largest component, of the last refinement's correction at which
/// a refined solve stops. Each refinement multiplies the error by about the condition number
/// times `f32::EPSILON` (1e-3 to 1e-4 measured on cloth-100's Newton matrices at k = 1e3 to
/// 1e9), so the solution is left within about 1e-9 of the exact one relative to its size:
/// below the 1e-6 of a rest length the Newton iteration's stopping rule asks of a correction,
/// and below a double-precision factorisation's own rounding on these matrices (1e-11 to
/// 1e-13) only by a few digits.
const REFINED: Real = 1e-6;

/// The most refinements of one solve, and the ratio of two successive corrections above which
/// the refinement is taken to stall (the factor's single precision does not resolve the
/// matrix).
const MAX_REFINEMENTS: usize = 8;
pub(crate) const STALLED: Real = 0.25;

impl std::fmt::Debug for Cholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cholesky")
            .field("n", &self.n)
            .field("nnz", &self.values.len())
            .field("factor_nnz", &self.factor.len())
            .field("single", &self.single)
            .finish()
    }
}

/// A factor with more than this many times the entries of the matrix (and more than
/// [`FILL_FLOOR`]) is not made: the fill is dense. A cloth's factor has about 5 times its
/// matrix's entries (cloth-100: 6.5e6 against 1.2e6); 1e4 coincident particles joined by
/// random springs would have a dense one, 4.5e8 entries (3.6 GB), refactorised in about 100 s
/// per step, where conjugate gradients take 0.4 s.
pub(crate) const MAX_FILL: usize = 64;
/// Factors below this many entries (80 MB) are made whatever their fill.
pub(crate) const FILL_FLOOR: usize = 10_000_000;

/// Why a [`Cholesky`] was not made for a pattern.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum NoFactor {
    /// The factor would have `entries`, more than [`MAX_FILL`] times the matrix's (and more
    /// than [`FILL_FLOOR`]): conjugate gradients serve better.
    DenseFill { entries: usize },
    /// The factor and its workspace need `bytes`, more than can be had.
    OutOfMemory { bytes: u128 },
}

/// The floating-point types whose zero is all zero bits.
trait ZeroBits: Copy {}
impl ZeroBits for f32 {}
impl ZeroBits for f64 {}

/// `len` zeros, or `Err` where the allocation fails. As `vec![0.0; len]`, the memory comes
/// zeroed from the allocator (for large buffers, pages the system maps in only when they are
/// written: a mixed-precision solver's double-precision factor costs no resident memory
/// until it is used).
fn zeros<T: ZeroBits>(len: usize) -> Result<Vec<T>, ()> {
    let layout = std::alloc::Layout::array::<T>(len).map_err(|_| ())?;
    if layout.size() == 0 {
        return Ok(Vec::new());
    }
    // SAFETY: the layout has a non-zero size.
    let ptr = unsafe { std::alloc::alloc_zeroed(layout) }.cast::<T>();
    if ptr.is_null() {
        return Err(());
    }
    // SAFETY: `ptr` was allocated by the global allocator with the layout of `[T; len]`, so
    // with `T`'s alignment and a capacity of `len`; its `len` elements are initialised,
    // all zero bits being `0.0` for `f32` and `f64`.
    Ok(unsafe { Vec::from_raw_parts(ptr, len, len) })
}

/// faer takes the supernodal factorisation over the simplicial one where its flops per entry
/// of the factor exceed 40 times this (its `SupernodalThreshold::AUTO` is 1). A matrix of
/// 3x3 blocks has supernodes at least 3 wide, so the supernodal kernels pay off sooner. On
/// backward Euler's Newton matrices (`benches/README.md`): cloth-6 to cloth-16 (8 to 40
/// flops per entry, simplicial under `AUTO`) factorise 2.2 to 3.7 times faster supernodal,
/// cloth-4 (8 to 10) 1.2 times; a hanging chain's block-tridiagonal matrix (2 to 3) stays
/// simplicial, which factorises it 1.6 times faster (chain-20) and solves 2.4 times faster
/// (chain-1000). The switch is at 5 flops per entry.
const SUPERNODAL_THRESHOLD: SupernodalThreshold = SupernodalThreshold(5.0 / 40.0);

impl Cholesky {
    /// The pattern and symbolic factorisation for `m`'s block structure, with the buffers of
    /// its factorisations; [`NoFactor`] where the factor's fill is dense or its buffers cannot
    /// be had. `single` asks for factorisations in single precision where they serve (the
    /// mixed precision above).
    pub fn new(m: &BlockMatrix, single: bool) -> Result<Self, NoFactor> {
        let nb = m.block_count();
        let n = 3 * nb;
        // Off-diagonal blocks of each block column, sorted by block row.
        let mut by_col: Vec<Vec<(usize, usize)>> = vec![Vec::new(); nb];
        for (b, &(i, j)) in m.off_rc.iter().enumerate() {
            by_col[j].push((i, b));
        }
        let mut off_rank = vec![0; m.off_rc.len()];
        let mut col_ptr = Vec::with_capacity(n + 1);
        let mut row_idx = Vec::new();
        col_ptr.push(0);
        for (j, col) in by_col.iter_mut().enumerate() {
            col.sort_unstable();
            for (rank, &(_, b)) in col.iter().enumerate() {
                off_rank[b] = rank;
            }
            for q in 0..3 {
                row_idx.extend(3 * j + q..3 * j + 3);
                for &(i, _) in col.iter() {
                    row_idx.extend(3 * i..3 * i + 3);
                }
                col_ptr.push(row_idx.len());
            }
        }
        let pattern = SymbolicSparseColMatRef::new_checked(n, n, &col_ptr, None, &row_idx);
        let params = CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SUPERNODAL_THRESHOLD,
            ..Default::default()
        };
        let symbolic =
            factorize_symbolic_cholesky(pattern, Side::Lower, Default::default(), params)
                .expect("symbolic Cholesky of a valid pattern");
        let entries = symbolic.len_val();
        if entries > FILL_FLOOR && entries > MAX_FILL * row_idx.len() {
            return Err(NoFactor::DenseFill { entries });
        }
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<Real>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<Real>(1, Par::Seq),
            symbolic.factorize_numeric_llt_scratch::<f32>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<f32>(1, Par::Seq),
        ]);
        // The single-precision buffers, and the refinement's, only where they serve.
        let (values32, factor32, work) = if single {
            (row_idx.len(), entries, n)
        } else {
            (0, 0, 0)
        };
        // A factor too large for the machine is an error of the step, not an abort here.
        let bytes = (entries as u128) * (8 + 4 * u128::from(single)) + req.size_bytes() as u128;
        let out_of_memory = |_| NoFactor::OutOfMemory { bytes };
        Ok(Cholesky {
            n,
            values: zeros(row_idx.len()).map_err(out_of_memory)?,
            values32: zeros(values32).map_err(out_of_memory)?,
            col_ptr,
            row_idx,
            off_rank,
            symbolic,
            factor32: zeros(factor32).map_err(out_of_memory)?,
            factor: zeros(entries).map_err(out_of_memory)?,
            held: Precision::Double,
            single,
            mixed: single,
            scale: zeros(work).map_err(out_of_memory)?,
            b: zeros(work).map_err(out_of_memory)?,
            r: zeros(work).map_err(out_of_memory)?,
            z32: zeros(work).map_err(out_of_memory)?,
            mem: MemBuffer::try_new(req).map_err(|_| NoFactor::OutOfMemory { bytes })?,
        })
    }

    /// Starts a new Newton solve: a mixed-precision solver tries single precision first
    /// again, so that what a solve does depends on its own matrices alone, not on the ones
    /// an earlier step stalled on, and a run resumed from a saved state steps as the
    /// uninterrupted one, bit for bit. Returns whether the factor held must be made anew for
    /// that: a double-precision factor of a mixed-precision solver may owe its precision to
    /// an earlier matrix (a single-precision one never does).
    pub fn restart(&mut self) -> bool {
        self.single = self.mixed;
        self.mixed && self.held == Precision::Double
    }

    /// Copies `m`'s blocks into the pattern and factorises. `Err` if `m` is not numerically
    /// positive definite. `positive` says that `m` is positive definite by construction:
    /// then a single-precision factorisation that fails is taken for a lack of precision and
    /// made again in double. Otherwise it is taken for the matrix's (a Newton matrix where
    /// springs buckle: on cloth-100, 215 of 215 such matrices failed in double precision
    /// too), and not made again.
    pub fn factorize(&mut self, m: &BlockMatrix, positive: bool) -> Result<(), LinearSolveFailure> {
        for (j, d) in m.diag.iter().enumerate() {
            for q in 0..3 {
                let start = self.col_ptr[3 * j + q];
                for r in q..3 {
                    self.values[start + r - q] = d[(r, q)];
                }
            }
        }
        for ((b, &(_, j)), &rank) in m.off.iter().zip(&m.off_rc).zip(&self.off_rank) {
            for q in 0..3 {
                let start = self.col_ptr[3 * j + q] + (3 - q) + 3 * rank;
                for r in 0..3 {
                    self.values[start + r] = b[(r, q)];
                }
            }
        }
        if self.single {
            if self.scale_matrix_to_single() && self.factorize_single() {
                self.held = Precision::Single;
                return Ok(());
            }
            if !positive {
                return Err(LinearSolveFailure::NotPositiveDefinite);
            }
            self.single = false;
        }
        self.factorize_double()
    }

    /// Sets `values32` to the matrix scaled symmetrically by powers of two, `S A S` with
    /// `S = diag(scale)` bringing every diagonal entry to between 1 and 4. The factorisation
    /// commutes with such a scaling bit for bit, so where `A`'s entries lie in single
    /// precision's range this changes nothing; where they do not (masses of 1e-40 kg or 1e40
    /// kg), it keeps them from underflowing to zero or overflowing to infinity. `false` where
    /// single precision cannot hold the matrix: a diagonal entry not positive and finite
    /// (then `A` is not positive definite), or a scaled entry beyond its range (then
    /// `|a_ij| > sqrt(a_ii a_jj)` by more than 1e38, which no positive definite matrix has).
    fn scale_matrix_to_single(&mut self) -> bool {
        for (c, s) in self.scale.iter_mut().enumerate() {
            let d = self.values[self.col_ptr[c]];
            if !(d > 0.0 && d.is_finite()) {
                return false;
            }
            *s = power_of_two(d.sqrt()).recip();
        }
        let mut finite = true;
        for c in 0..self.n {
            let range = self.col_ptr[c]..self.col_ptr[c + 1];
            for k in range {
                let v = (self.values[k] * self.scale[self.row_idx[k]] * self.scale[c]) as f32;
                finite &= v.is_finite();
                self.values32[k] = v;
            }
        }
        finite
    }

    /// The single-precision solution `z32` of `S A S z = unit S r` taken back to that of
    /// `A x = r`: `x = S z / unit`, into `x`.
    fn scale_from_single(&self, unit: Real, x: &mut [Real]) {
        for ((x, &z), &s) in x.iter_mut().zip(&self.z32).zip(&self.scale) {
            *x = Real::from(z) * s / unit;
        }
    }

    /// Factorises `values32` into `factor32`; whether it was positive definite.
    fn factorize_single(&mut self) -> bool {
        let pattern = (self.n, &self.col_ptr[..], &self.row_idx[..]);
        let mem = MemStack::new(&mut self.mem);
        numeric_llt(
            &self.symbolic,
            pattern,
            &self.values32,
            &mut self.factor32,
            mem,
        )
    }

    /// Factorises `values` into `factor`; `Err` if not positive definite.
    fn factorize_double(&mut self) -> Result<(), LinearSolveFailure> {
        self.held = Precision::Double;
        let pattern = (self.n, &self.col_ptr[..], &self.row_idx[..]);
        let mem = MemStack::new(&mut self.mem);
        if numeric_llt(&self.symbolic, pattern, &self.values, &mut self.factor, mem) {
            Ok(())
        } else {
            Err(LinearSolveFailure::NotPositiveDefinite)
        }
    }

    /// Applies the last factorisation's inverse to `rhs` in place: one solve with the factor,
    /// in its precision (within about 1e-3 of the exact solution, relative to its size, in
    /// single precision). For preconditioners and for iterations that correct their own
    /// residual.
    pub fn precondition_in_place(&mut self, rhs: &mut [Real]) {
        match self.held {
            Precision::Double => {
                let mem = MemStack::new(&mut self.mem);
                solve_llt(&self.symbolic, &self.factor, rhs, mem);
            }
            Precision::Single => match scale_to_single(&self.scale, rhs, &mut self.z32) {
                Some(unit) => {
                    self.solve_single();
                    self.scale_from_single(unit, rhs);
                }
                None => rhs.fill(0.0),
            },
        }
    }

    /// `z32 = L^-T L^-1 z32` with the single-precision factor.
    fn solve_single(&mut self) {
        let mem = MemStack::new(&mut self.mem);
        solve_llt(&self.symbolic, &self.factor32, &mut self.z32, mem);
    }

    /// Solves `A x = b` in place with the last factorisation: in double precision, or in
    /// single precision refined in double to [`REFINED`]. Where the refinement stalls, the
    /// matrix is factorised again in double precision, which can find it not positive
    /// definite after all: then `Err`.
    pub fn solve_in_place(&mut self, rhs: &mut [Real]) -> Result<(), LinearSolveFailure> {
        self.refine_in_place(rhs, REFINED)
    }

    /// [`Cholesky::solve_in_place`] to the relative correction `tolerance` instead of
    /// [`REFINED`]: at [`STALLED`], a solve checked by one refinement, for a preconditioner
    /// whose quality must be known (the refinement stalls where single precision does not
    /// resolve the matrix, and double precision takes over).
    pub fn refine_in_place(
        &mut self,
        rhs: &mut [Real],
        tolerance: Real,
    ) -> Result<(), LinearSolveFailure> {
        if self.held == Precision::Double {
            self.precondition_in_place(rhs);
            return Ok(());
        }
        self.b.copy_from_slice(rhs);
        self.precondition_in_place(rhs);
        let mut last = Real::INFINITY;
        for _ in 0..MAX_REFINEMENTS {
            // r = b - A x, in double precision.
            symmetric_mul(&self.col_ptr, &self.row_idx, &self.values, rhs, &mut self.r);
            for (r, &b) in self.r.iter_mut().zip(&self.b) {
                *r = b - *r;
            }
            let Some(unit) = scale_to_single(&self.scale, &self.r, &mut self.z32) else {
                // The residual is zero: `x` solves the system exactly.
                return Ok(());
            };
            self.solve_single();
            let (mut size, mut correction, mut finite) = (0.0 as Real, 0.0 as Real, true);
            for ((x, &z), &s) in rhs.iter_mut().zip(&self.z32).zip(&self.scale) {
                let dx = Real::from(z) * s / unit;
                *x += dx;
                size = size.max(x.abs());
                correction = correction.max(dx.abs());
                finite &= x.is_finite();
            }
            // (A value beyond single precision's range is no solution either.)
            if finite && correction <= tolerance * size {
                return Ok(());
            }
            if !finite || correction > STALLED * last {
                break;
            }
            last = correction;
        }
        // Single precision does not resolve this matrix: it is made again in double, and so
        // are the ones after it.
        self.single = false;
        self.factorize_double()?;
        rhs.copy_from_slice(&self.b);
        self.precondition_in_place(rhs);
        Ok(())
    }
}

/// Sets `z32` to `S r` (`S = diag(scale)`) times a power of two that brings its largest
/// component to between 1 and 2, in single precision, and returns that power: single
/// precision's range then holds whatever the units of `r` (a right-hand side of 1e-47 N s
/// would underflow to zero). `None` where `r` is zero (the solution is zero).
fn scale_to_single(scale: &[Real], r: &[Real], z32: &mut [f32]) -> Option<Real> {
    let largest = r
        .iter()
        .zip(scale)
        .fold(0.0 as Real, |m, (r, s)| m.max((r * s).abs()));
    if largest == 0.0 {
        return None;
    }
    // (A non-finite `r` gives a non-finite solution, which the caller finds.)
    let unit = if largest.is_finite() {
        power_of_two(largest).recip()
    } else {
        1.0
    };
    for ((z, &r), &s) in z32.iter_mut().zip(r).zip(scale) {
        *z = (r * s * unit) as f32;
    }
    Some(unit)
}

/// The power of two `2^e` with `2^e <= x < 2^(e+1)`, for a positive finite `x`.
fn power_of_two(x: Real) -> Real {
    let e = x.log2().floor().clamp(-1000.0, 1000.0);
    (2.0 as Real).powi(e as i32)
}

/// faer's numeric `LL^T` of the matrix whose lower triangle `values` has the pattern `(n,
/// col_ptr, row_idx)`, into `factor`; whether it was positive definite.
fn numeric_llt<T: faer::traits::ComplexField>(
    symbolic: &SymbolicCholesky<usize>,
    (n, col_ptr, row_idx): (usize, &[usize], &[usize]),
    values: &[T],
    factor: &mut [T],
    mem: &mut MemStack,
) -> bool {
    let pattern = SymbolicSparseColMatRef::new_checked(n, n, col_ptr, None, row_idx);
    symbolic
        .factorize_numeric_llt(
            factor,
            SparseColMatRef::new(pattern, values),
            Side::Lower,
            LltRegularization::default(),
            Par::Seq,
            mem,
            Default::default(),
        )
        .is_ok()
}

/// `rhs = L^-T L^-1 rhs` with faer's factor `factor` of `symbolic`.
fn solve_llt<T: faer::traits::ComplexField>(
    symbolic: &SymbolicCholesky<usize>,
    factor: &[T],
    rhs: &mut [T],
    mem: &mut MemStack,
) {
    let n = rhs.len();
    LltRef::new(symbolic, factor).solve_in_place_with_conj(
        Conj::No,
        MatMut::from_column_major_slice_mut(rhs, n, 1),
        Par::Seq,
        mem,
    );
}

/// `y = A x` for the symmetric matrix whose lower triangle is stored by columns
/// (`col_ptr`, `row_idx`, `values`).
fn symmetric_mul(
    col_ptr: &[usize],
    row_idx: &[usize],
    values: &[Real],
    x: &[Real],
    y: &mut [Real],
) {
    y.fill(0.0);
    for (j, range) in col_ptr.windows(2).enumerate() {
        let (rows, vals) = (&row_idx[range[0]..range[1]], &values[range[0]..range[1]]);
        let xj = x[j];
        let mut yj = 0.0;
        for (&i, &v) in rows.iter().zip(vals) {
            y[i] += v * xj;
            if i != j {
                yj += v * x[i];
            }
        }
        y[j] += yj;
    }
}

/// `A` as a faer linear operator.
#[derive(Debug)]
struct Operator<'a>(&'a BlockMatrix);

/// Block-Jacobi preconditioner: the inverses of the diagonal blocks.
#[derive(Debug)]
struct BlockJacobi<'a>(&'a [Mat3]);

fn column(m: MatRef<'_, Real>) -> Vec3Slice<'_> {
    Vec3Slice(m)
}

struct Vec3Slice<'a>(MatRef<'a, Real>);

impl Vec3Slice<'_> {
    fn block(&self, i: usize) -> Vec3 {
        Vec3::new(
            self.0[(3 * i, 0)],
            self.0[(3 * i + 1, 0)],
            self.0[(3 * i + 2, 0)],
        )
    }
}

impl LinOp<Real> for Operator<'_> {
    fn apply_scratch(&self, _rhs_ncols: usize, _par: Par) -> StackReq {
        StackReq::EMPTY
    }
    fn nrows(&self) -> usize {
        3 * self.0.block_count()
    }
    fn ncols(&self) -> usize {
        3 * self.0.block_count()
    }
    fn apply(&self, out: MatMut<'_, Real>, rhs: MatRef<'_, Real>, _par: Par, _s: &mut MemStack) {
        // faer's CG keeps its vectors in column-major workspace, so its columns are slices.
        let x = rhs.col(0).try_as_col_major().expect("a contiguous column");
        let y = out
            .col_mut(0)
            .try_as_col_major_mut()
            .expect("a contiguous column");
        self.0.mul(x.as_slice(), y.as_slice_mut());
    }
    fn conj_apply(&self, out: MatMut<'_, Real>, rhs: MatRef<'_, Real>, par: Par, s: &mut MemStack) {
        self.apply(out, rhs, par, s)
    }
}

impl LinOp<Real> for BlockJacobi<'_> {
    fn apply_scratch(&self, _rhs_ncols: usize, _par: Par) -> StackReq {
        StackReq::EMPTY
    }
    fn nrows(&self) -> usize {
        3 * self.0.len()
    }
    fn ncols(&self) -> usize {
        3 * self.0.len()
    }
    fn apply(
        &self,
        mut out: MatMut<'_, Real>,
        rhs: MatRef<'_, Real>,
        _par: Par,
        _s: &mut MemStack,
    ) {
        let x = column(rhs);
        for (i, inv) in self.0.iter().enumerate() {
            let yi = inv * x.block(i);
            for c in 0..3 {
                out[(3 * i + c, 0)] = yi[c];
            }
        }
    }
    fn conj_apply(&self, out: MatMut<'_, Real>, rhs: MatRef<'_, Real>, par: Par, s: &mut MemStack) {
        self.apply(out, rhs, par, s)
    }
}

impl Precond<Real> for BlockJacobi<'_> {}

/// Preconditioned conjugate gradients (faer's) with a block-Jacobi preconditioner; buffers
/// are kept between solves.
pub(crate) struct ConjugateGradient {
    inv_diag: Vec<Mat3>,
    rhs: Vec<Real>,
    mem: MemBuffer,
}

/// Why a linear solve failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum LinearSolveFailure {
    /// The matrix (or a diagonal block) is not positive definite.
    NotPositiveDefinite,
}

impl std::fmt::Debug for ConjugateGradient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ConjugateGradient")
            .field("unknowns", &self.rhs.len())
            .finish()
    }
}

impl ConjugateGradient {
    pub fn new(m: &BlockMatrix) -> Self {
        let nb = m.block_count();
        let req = conjugate_gradient_scratch::<Real>(
            BlockJacobi(&vec![Mat3::zeros(); nb]),
            Operator(m),
            1,
            Par::Seq,
        );
        ConjugateGradient {
            inv_diag: vec![Mat3::zeros(); nb],
            rhs: vec![0.0; 3 * nb],
            mem: MemBuffer::new(req),
        }
    }

    /// Solves `A x = b` (b given in `x`, overwritten with the solution) to the relative
    /// residual `tolerance` within `max_iterations`; returns the iterations taken.
    pub fn solve_in_place(
        &mut self,
        m: &BlockMatrix,
        x: &mut [Real],
        tolerance: Real,
        max_iterations: usize,
    ) -> Result<usize, LinearSolveFailure> {
        for (inv, d) in self.inv_diag.iter_mut().zip(&m.diag) {
            *inv = d
                .cholesky()
                .ok_or(LinearSolveFailure::NotPositiveDefinite)?
                .inverse();
        }
        self.rhs.copy_from_slice(x);
        x.fill(0.0);
        let n = x.len();
        let params = CgParams {
            abs_tolerance: 0.0,
            rel_tolerance: tolerance,
            max_iters: max_iterations,
            // With `InitialGuessStatus::Zero`, faer 0.24.4 leaves its residual buffer
            // uninitialised; start from the explicit zero guess instead (one more product).
            initial_guess: faer::matrix_free::InitialGuessStatus::MaybeNonZero,
            ..Default::default()
        };
        let result = conjugate_gradient(
            MatMut::from_column_major_slice_mut(x, n, 1),
            BlockJacobi(&self.inv_diag),
            Operator(m),
            MatRef::from_column_major_slice(&self.rhs, n, 1),
            params,
            |_| {},
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
        use faer::matrix_free::conjugate_gradient::CgError;
        match result {
            Ok(info) => Ok(info.iter_count),
            // An inexact direction is still useful to Newton: keep what CG reached.
            Err(CgError::NoConvergence { .. }) => Ok(max_iterations),
            Err(_) => Err(LinearSolveFailure::NotPositiveDefinite),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A factor's buffers that cannot be had are an error, not an abort: 2^45 numbers are
    /// 256 TB, past any machine's address space (47 bits).
    #[test]
    fn buffers_beyond_memory_are_an_error() {
        assert!(zeros::<Real>(1 << 45).is_err());
        assert_eq!(zeros::<f32>(3), Ok(vec![0.0; 3]));
    }

    /// Two free particles joined by one spring, with diagonal blocks `a` and `b` and the
    /// off-diagonal block `-c I`.
    fn pair(a: Mat3, b: Mat3, c: Real) -> BlockMatrix {
        let mut m = BlockMatrix::new(&[1.0, 1.0], [(0, 1)], std::iter::empty());
        m.diag.copy_from_slice(&[a, b]);
        m.off[0] = -Mat3::identity() * c;
        m
    }

    #[test]
    fn an_indefinite_diagonal_block_is_found_and_would_fail_the_factorisation() {
        let spd = Mat3::from_diagonal(&Vec3::new(2.0, 3.0, 4.0));
        // The normal direction of a particle whose compressed springs outweigh its mass.
        let negative = Mat3::from_diagonal(&Vec3::new(2.0, 3.0, -1e-3));
        let m = pair(spd, negative, 0.5);
        assert!(m.has_indefinite_diagonal());
        let mut cholesky = Cholesky::new(&m, false).expect("a small pattern");
        assert!(cholesky.factorize(&m, false).is_err());
    }

    #[test]
    fn positive_diagonal_blocks_say_nothing_of_the_whole() {
        let spd = Mat3::identity();
        // Each block is positive definite, but the coupling makes the pair indefinite
        // (eigenvalues 1 -+ 2): the test must not claim more than the blocks show.
        let m = pair(spd, spd, 2.0);
        assert!(!m.has_indefinite_diagonal());
        let mut cholesky = Cholesky::new(&m, false).expect("a small pattern");
        assert!(cholesky.factorize(&m, false).is_err());
        // Positive definite coupled blocks factorise.
        let m = pair(spd, spd, 0.5);
        assert!(!m.has_indefinite_diagonal());
        assert!(cholesky.factorize(&m, true).is_ok());
    }

    #[test]
    fn an_eigenvalue_within_the_slack_is_not_called_indefinite() {
        // An eigenvalue of -1e-12 times the trace: rounding could give either sign, so the
        // sparse factorisation is left to judge.
        let nearly = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -2e-12));
        let m = pair(Mat3::identity(), nearly, 0.0);
        assert!(!m.has_indefinite_diagonal());
        let clearly = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -2e-8));
        assert!(pair(Mat3::identity(), clearly, 0.0).has_indefinite_diagonal());
    }

    /// A chain of `n` free particles of unit mass joined by springs of stiffness `k` (its
    /// Newton matrix at rest, `h = 1`, the stiffness along the chain's direction `u` and a
    /// tenth of it across): condition about `4 k`.
    fn chain(n: usize, k: Real) -> BlockMatrix {
        let springs: Vec<(usize, usize)> = (1..n).map(|i| (i - 1, i)).collect();
        let mut m = BlockMatrix::new(&vec![1.0; n], springs, std::iter::empty());
        let u = Vec3::new(1.0, 2.0, 2.0) / 3.0;
        let block = (u * u.transpose()) * k + Mat3::identity() * (0.1 * k);
        for d in &mut m.diag {
            *d = Mat3::identity();
        }
        for (b, &(i, j)) in m.off_rc.clone().iter().enumerate() {
            m.diag[i] += block;
            m.diag[j] += block;
            m.off[b] = -block;
        }
        m
    }

    /// The largest component of `a - b` relative to the largest of `b`.
    fn relative(a: &[Real], b: &[Real]) -> Real {
        let size = b.iter().fold(0.0 as Real, |s, x| s.max(x.abs()));
        a.iter()
            .zip(b)
            .fold(0.0 as Real, |e, (x, y)| e.max((x - y).abs()))
            / size
    }

    #[test]
    fn a_mixed_precision_solve_is_refined_to_the_double_precision_solution() {
        let n = 200;
        let b: Vec<Real> = (0..3 * n)
            .map(|i| ((i * 37) % 101) as Real - 50.0)
            .collect();
        // Conditions from 4e2 to 4e10: within single precision's reach, near its limit (the
        // refinement stalls, and double precision takes over), and beyond it (the
        // factorisation fails, the matrix being positive definite by construction).
        let mut paths = Vec::new();
        for k in [1e2, 1e6, 1e7, 1e10] {
            let m = chain(n, k);
            let mut double = Cholesky::new(&m, false).unwrap();
            double.factorize(&m, true).unwrap();
            let mut exact = b.clone();
            double.solve_in_place(&mut exact).unwrap();
            let mut mixed = Cholesky::new(&m, true).unwrap();
            mixed.factorize(&m, true).unwrap();
            let factorised = mixed.held;
            let mut once = b.clone();
            mixed.precondition_in_place(&mut once);
            let mut refined = b.clone();
            mixed.solve_in_place(&mut refined).unwrap();
            paths.push((factorised, mixed.held));
            // The refinement stops once its last correction is below `REFINED` of the
            // solution and the corrections contract by at least `STALLED` (otherwise double
            // precision takes over), so what is left is below REFINED * STALLED / (1 -
            // STALLED) = REFINED / 3 of it; double precision's own rounding is far below.
            let error = relative(&refined, &exact);
            let once = relative(&once, &exact);
            println!(
                "k = {k:e}: one solve {once:.1e}, refined {error:.1e}, {factorised:?} then {:?}",
                mixed.held
            );
            assert!(error <= REFINED / 3.0, "k = {k:e}: refined to {error:e}");
            if factorised == Precision::Single {
                // A single-precision solve alone is that precision's: more than the
                // refinement leaves, and at least f32's rounding.
                assert!(once > error && once > 1e-8, "k = {k:e}: one solve {once:e}");
            } else {
                assert_eq!(once, 0.0, "k = {k:e}: the double-precision factor's solve");
            }
        }
        use Precision::{Double, Single};
        assert_eq!(
            paths,
            [
                (Single, Single),
                (Single, Single),
                (Single, Double),
                (Double, Double)
            ]
        );
    }
}
