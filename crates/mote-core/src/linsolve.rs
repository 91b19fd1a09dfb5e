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
    CholeskySymbolicParams, SymbolicCholesky, factorize_symbolic_cholesky,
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
pub(crate) struct Cholesky {
    n: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    values: Vec<Real>,
    /// Rank of each off-diagonal block among the off-diagonal blocks of its block column.
    off_rank: Vec<usize>,
    symbolic: SymbolicCholesky<usize>,
    factor: Vec<Real>,
    mem: MemBuffer,
}

impl std::fmt::Debug for Cholesky {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cholesky")
            .field("n", &self.n)
            .field("nnz", &self.values.len())
            .field("factor_nnz", &self.factor.len())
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
    /// The pattern and symbolic factorisation for `m`'s block structure, or the number of
    /// entries the factor would have if that is more than [`MAX_FILL`] times the matrix's
    /// (and more than [`FILL_FLOOR`]).
    pub fn new(m: &BlockMatrix) -> Result<Self, usize> {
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
            return Err(entries);
        }
        let factor = vec![0.0; entries];
        let req = StackReq::any_of(&[
            symbolic.factorize_numeric_llt_scratch::<Real>(Par::Seq, Default::default()),
            symbolic.solve_in_place_scratch::<Real>(1, Par::Seq),
        ]);
        Ok(Cholesky {
            n,
            values: vec![0.0; row_idx.len()],
            col_ptr,
            row_idx,
            off_rank,
            symbolic,
            factor,
            mem: MemBuffer::new(req),
        })
    }

    /// Copies `m`'s blocks into the pattern and factorises. `Err` if `m` is not numerically
    /// positive definite.
    pub fn factorize(&mut self, m: &BlockMatrix) -> Result<(), LinearSolveFailure> {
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
        let pattern = SymbolicSparseColMatRef::new_checked(
            self.n,
            self.n,
            &self.col_ptr,
            None,
            &self.row_idx,
        );
        let a = SparseColMatRef::new(pattern, &self.values);
        self.symbolic
            .factorize_numeric_llt(
                &mut self.factor,
                a,
                Side::Lower,
                LltRegularization::default(),
                Par::Seq,
                MemStack::new(&mut self.mem),
                Default::default(),
            )
            .map(|_| ())
            .map_err(|_| LinearSolveFailure::NotPositiveDefinite)
    }

    /// Solves `A x = b` in place with the last factorisation.
    pub fn solve_in_place(&mut self, rhs: &mut [Real]) {
        let llt = faer::sparse::linalg::cholesky::LltRef::new(&self.symbolic, &self.factor);
        let n = self.n;
        llt.solve_in_place_with_conj(
            Conj::No,
            MatMut::from_column_major_slice_mut(rhs, n, 1),
            Par::Seq,
            MemStack::new(&mut self.mem),
        );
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
        let mut cholesky = Cholesky::new(&m).expect("a small pattern");
        assert!(cholesky.factorize(&m).is_err());
    }

    #[test]
    fn positive_diagonal_blocks_say_nothing_of_the_whole() {
        let spd = Mat3::identity();
        // Each block is positive definite, but the coupling makes the pair indefinite
        // (eigenvalues 1 -+ 2): the test must not claim more than the blocks show.
        let m = pair(spd, spd, 2.0);
        assert!(!m.has_indefinite_diagonal());
        let mut cholesky = Cholesky::new(&m).expect("a small pattern");
        assert!(cholesky.factorize(&m).is_err());
        // Positive definite coupled blocks factorise.
        let m = pair(spd, spd, 0.5);
        assert!(!m.has_indefinite_diagonal());
        assert!(cholesky.factorize(&m).is_ok());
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
}
