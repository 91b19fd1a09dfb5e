//! The published coefficients of the explicit adaptive pairs, with their embedded error
//! estimates and continuous extensions (dense output).
//!
//! - Tsitouras 5(4): Ch. Tsitouras, "Runge–Kutta pairs of order 5(4) satisfying only the
//!   first column simplifying assumption", Comput. Math. Appl. 62 (2011) 770–775; the
//!   interpolant's expanded polynomials as tabulated by OrdinaryDiffEq.jl.
//! - Dormand–Prince 8(5,3): E. Hairer, S. P. Nørsett and G. Wanner, Solving Ordinary
//!   Differential Equations I, 2nd ed., Springer 1993, section II.10 and the code DOP853
//!   (its error estimate combines a fifth- and a third-order one; the seventh-order dense
//!   output needs three more stages).

// The coefficients are written with the digits the sources give; the compiler rounds each
// to the nearest f64, and some carry a digit more than an f64 holds.
#![allow(clippy::excessive_precision)]

use crate::math::Real;

/// Stage count of the largest tableau (DOP853 with its dense-output stages).
pub(super) const MAX_STAGES: usize = 16;

/// An explicit Runge–Kutta pair: stages `k_i = F(t + c_i h, y + h sum_j a_ij k_j)`, the
/// solution `y + h sum b_i k_i` and its error estimate, all over the first `stages` stages;
/// stage `stages` (index) is the derivative at the new solution (first same as last).
#[derive(Debug)]
pub(super) struct Tableau {
    /// The method's name in the literature.
    pub name: &'static str,
    /// Stages before the solution.
    pub stages: usize,
    /// Stages of the dense output: the stages, the derivative at the solution, and any more.
    pub dense_stages: usize,
    /// Order of the solution.
    pub order: u32,
    /// Order of the error estimate (the controller's exponent is `1/(estimate_order + 1)`).
    pub estimate_order: u32,
    pub c: [Real; MAX_STAGES],
    pub a: [[Real; MAX_STAGES]; MAX_STAGES],
    pub b: [Real; MAX_STAGES],
    /// Weights of the error estimate, over `stages + 1` stages (the last one the derivative
    /// at the solution): `err = h sum e_i k_i`.
    pub e: [Real; MAX_STAGES],
    /// A second, lower-order estimate combined with the first (DOP853's third-order one).
    pub e_low: Option<[Real; MAX_STAGES]>,
    /// The dense output's weights at fraction `s` of the step: `y(s) = y + h sum w_i(s) k_i`
    /// over `dense_stages` stages.
    pub weights: fn(Real, &mut [Real; MAX_STAGES]),
    /// The rows above with their zero weights left out (derived by [`Tableau::with_sums`]).
    pub sums: Sums,
}

/// The nonzero weights of one sum over the stages, in stage order: what a stage's state,
/// the solution and the error estimate loop over (zero weights are skipped, not added).
#[derive(Debug, Clone, Copy)]
pub(super) struct Terms {
    len: usize,
    stage: [usize; MAX_STAGES],
    weight: [Real; MAX_STAGES],
}

impl Terms {
    const NONE: Terms = Terms {
        len: 0,
        stage: [0; MAX_STAGES],
        weight: [0.0; MAX_STAGES],
    };

    /// The nonzero entries of `row[..len]`.
    const fn of(row: &[Real; MAX_STAGES], len: usize) -> Terms {
        let mut terms = Terms::NONE;
        let mut j = 0;
        while j < len {
            if row[j] != 0.0 {
                terms.stage[terms.len] = j;
                terms.weight[terms.len] = row[j];
                terms.len += 1;
            }
            j += 1;
        }
        terms
    }

    /// `(stage, weight)` of each nonzero weight, in stage order.
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = (usize, Real)> + '_ {
        let n = self.len;
        self.stage[..n]
            .iter()
            .copied()
            .zip(self.weight[..n].iter().copied())
    }
}

/// A tableau's sums as [`Terms`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Sums {
    /// Stage `s`'s state, over the stages before it.
    pub a: [Terms; MAX_STAGES],
    /// The solution, over the `stages` stages.
    pub b: Terms,
    /// The error estimates, over the stages and the derivative at the solution where their
    /// weight on it is nonzero.
    pub e: Terms,
    pub e_low: Option<Terms>,
}

impl Sums {
    const NONE: Sums = Sums {
        a: [Terms::NONE; MAX_STAGES],
        b: Terms::NONE,
        e: Terms::NONE,
        e_low: None,
    };
}

impl Tableau {
    /// The tableau with its [`Sums`] derived from its rows.
    const fn with_sums(mut self) -> Tableau {
        let mut s = 0;
        while s < self.dense_stages {
            self.sums.a[s] = Terms::of(&self.a[s], s);
            s += 1;
        }
        self.sums.b = Terms::of(&self.b, self.stages);
        let last = if self.e[self.stages] != 0.0 {
            self.stages + 1
        } else {
            self.stages
        };
        self.sums.e = Terms::of(&self.e, last);
        if let Some(e_low) = &self.e_low {
            self.sums.e_low = Some(Terms::of(e_low, last));
        }
        self
    }
}

/// Tsitouras 5(4): seven stages, the seventh the derivative at the solution (FSAL).
pub(super) static TSIT5: Tableau = Tableau {
    name: "Tsitouras 5(4)",
    stages: 6,
    dense_stages: 7,
    order: 5,
    estimate_order: 4,
    c: pad([0.0, 0.161, 0.327, 0.9, 0.980_025_540_904_509_7, 1.0, 1.0]),
    a: rows(&[
        &[],
        &[0.161],
        &[-0.008_480_655_492_356_989, 0.335_480_655_492_357],
        &[
            2.897_153_057_105_493_5,
            -6.359_448_489_975_075,
            4.362_295_432_869_581_5,
        ],
        &[
            5.325_864_828_439_257,
            -11.748_883_564_062_828,
            7.495_539_342_889_836_5,
            -0.092_495_066_361_755_25,
        ],
        &[
            5.861_455_442_946_42,
            -12.920_969_317_847_11,
            8.159_367_898_576_159,
            -0.071_584_973_281_401,
            -0.028_269_050_394_068_383,
        ],
        &TSIT5_B,
    ]),
    b: pad(TSIT5_B),
    e: pad([
        -0.001_780_011_052_225_777_1,
        -0.000_816_434_459_656_746_9,
        0.007_880_878_010_261_995,
        -0.144_711_007_173_262_9,
        0.582_357_165_452_555_2,
        -0.458_082_105_929_186_97,
        1.0 / 66.0,
    ]),
    e_low: None,
    weights: tsit5_weights,
    sums: Sums::NONE,
}
.with_sums();

const TSIT5_B: [Real; 6] = [
    0.096_460_766_818_065_23,
    0.01,
    0.479_889_650_414_499_6,
    1.379_008_574_103_742,
    -3.290_069_515_436_081,
    2.324_710_524_099_774,
];

/// Tsitouras' continuous extension: `w_i(s) = sum_k r_ik s^k`.
fn tsit5_weights(s: Real, w: &mut [Real; MAX_STAGES]) {
    const R: [[Real; 4]; 7] = [
        [
            1.0,
            -2.763_706_197_274_826,
            2.913_255_461_821_912_6,
            -1.053_088_497_729_021_6,
        ],
        [0.0, 0.131_7, -0.223_4, 0.101_7],
        [
            0.0,
            3.930_296_236_894_751_6,
            -5.941_033_872_131_505,
            2.490_627_285_651_253,
        ],
        [
            0.0,
            -12.411_077_166_933_676,
            30.338_188_630_282_32,
            -16.548_102_889_244_902,
        ],
        [
            0.0,
            37.509_313_416_511_04,
            -88.178_904_894_766_4,
            47.379_521_962_819_28,
        ],
        [
            0.0,
            -27.896_526_289_197_286,
            65.091_894_674_793_66,
            -34.870_657_861_496_61,
        ],
        [0.0, 1.5, -4.0, 2.5],
    ];
    for (wi, r) in w.iter_mut().zip(&R) {
        *wi = s * (r[0] + s * (r[1] + s * (r[2] + s * r[3])));
    }
}

/// Dormand–Prince 8(5,3): twelve stages, the derivative at the solution, and three more
/// stages for the seventh-order dense output.
pub(super) static DOP853: Tableau = Tableau {
    name: "Dormand-Prince 8(5,3)",
    stages: 12,
    dense_stages: 16,
    order: 8,
    estimate_order: 7,
    c: DOP853_C,
    a: DOP853_A,
    b: DOP853_A[12],
    e: dop853_e5(),
    e_low: Some(dop853_e3()),
    weights: dop853_weights,
    sums: Sums::NONE,
}
.with_sums();

const DOP853_C: [Real; MAX_STAGES] = [
    0.0,
    0.052_600_151_958_767_73,
    0.078_900_227_938_151_6,
    0.118_350_341_907_227_4,
    0.281_649_658_092_772_6,
    1.0 / 3.0,
    0.25,
    4.0 / 13.0,
    127.0 / 195.0,
    0.6,
    6.0 / 7.0,
    1.0,
    1.0,
    0.1,
    0.2,
    7.0 / 9.0,
];

const DOP853_A: [[Real; MAX_STAGES]; MAX_STAGES] = rows(&[
    &[],
    &[5.260_015_195_876_773e-2],
    &[1.972_505_698_453_79e-2, 5.917_517_095_361_37e-2],
    &[2.958_758_547_680_685e-2, 0.0, 8.876_275_643_042_055e-2],
    &[
        2.413_651_341_592_667e-1,
        0.0,
        -8.845_494_793_282_861e-1,
        9.248_340_032_617_92e-1,
    ],
    &[
        3.703_703_703_703_703_7e-2,
        0.0,
        0.0,
        1.708_286_087_294_738_6e-1,
        1.254_676_875_668_224_2e-1,
    ],
    &[
        3.710_937_5e-2,
        0.0,
        0.0,
        1.702_522_110_195_440_4e-1,
        6.021_653_898_045_596e-2,
        -1.757_812_5e-2,
    ],
    &[
        3.709_200_011_850_479e-2,
        0.0,
        0.0,
        1.703_839_257_122_4e-1,
        1.072_620_304_463_732_8e-1,
        -1.531_943_774_862_440_2e-2,
        8.273_789_163_814_023e-3,
    ],
    &[
        6.241_109_587_160_757e-1,
        0.0,
        0.0,
        -3.360_892_629_446_941_4,
        -8.682_193_468_417_26e-1,
        2.759_209_969_944_670_7e1,
        2.015_406_755_047_789_4e1,
        -4.348_988_418_106_996e1,
    ],
    &[
        4.776_625_364_382_643_6e-1,
        0.0,
        0.0,
        -2.488_114_619_971_667_7,
        -5.902_908_268_368_43e-1,
        2.123_005_144_818_119_4e1,
        1.527_923_363_288_242_4e1,
        -3.328_821_096_898_486e1,
        -2.033_120_170_850_862_7e-2,
    ],
    &[
        -9.371_424_300_859_873e-1,
        0.0,
        0.0,
        5.186_372_428_844_064,
        1.091_437_348_996_729_6,
        -8.149_787_010_746_927,
        -1.852_006_565_999_696e1,
        2.273_948_709_935_050_5e1,
        2.493_605_552_679_652_3,
        -3.046_764_471_898_219_5,
    ],
    &[
        2.273_310_147_516_538,
        0.0,
        0.0,
        -1.053_449_546_673_725e1,
        -2.000_872_058_224_862_5,
        -1.795_893_186_311_88e1,
        2.794_888_452_941_996e1,
        -2.858_998_277_135_023_7,
        -8.872_856_933_530_63,
        1.236_056_717_579_430_3e1,
        6.433_927_460_157_636e-1,
    ],
    &[
        5.429_373_411_656_876e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        4.450_312_892_752_409,
        1.891_517_899_314_500_3,
        -5.801_203_960_010_585,
        3.111_643_669_578_199e-1,
        -1.521_609_496_625_161e-1,
        2.013_654_008_040_303_4e-1,
        4.471_061_572_777_259e-2,
    ],
    &[
        5.616_750_228_304_795_4e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        2.535_002_102_166_248e-1,
        -2.462_390_374_708_025e-1,
        -1.241_914_232_638_163_7e-1,
        1.532_917_982_787_657e-1,
        8.201_052_295_634_69e-3,
        7.567_897_660_545_7e-3,
        -8.298e-3,
    ],
    &[
        3.183_464_816_350_214e-2,
        0.0,
        0.0,
        0.0,
        0.0,
        2.830_090_967_236_677_6e-2,
        5.354_198_830_743_856_6e-2,
        -5.492_374_857_139_099e-2,
        0.0,
        0.0,
        -1.083_473_286_972_493_2e-4,
        3.825_710_908_356_584e-4,
        -3.404_650_086_874_045_6e-4,
        1.413_124_436_746_325e-1,
    ],
    &[
        -4.288_963_015_837_919_4e-1,
        0.0,
        0.0,
        0.0,
        0.0,
        -4.697_621_415_361_164,
        7.683_421_196_062_599,
        4.068_989_818_397_11,
        3.567_271_874_552_811e-1,
        0.0,
        0.0,
        0.0,
        -1.399_024_165_159_014_5e-3,
        2.947_514_789_152_772_4,
        -9.150_958_472_179_87,
    ],
]);

/// DOP853's fifth-order error weights.
const fn dop853_e5() -> [Real; MAX_STAGES] {
    pad([
        0.131_200_449_941_948_8e-1,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.122_515_644_637_620_4e1,
        -0.495_758_949_657_250_2,
        0.166_437_718_245_498_65e1,
        -0.350_328_848_749_973_7,
        0.334_179_118_713_017_5,
        0.819_232_064_851_157_1e-1,
        -0.223_553_078_638_862_9e-1,
    ])
}

/// DOP853's third-order error weights: `b` minus the third-order solution.
const fn dop853_e3() -> [Real; MAX_STAGES] {
    let mut e = DOP853_A[12];
    e[0] -= 0.244_094_488_188_976_38;
    e[8] -= 0.733_846_688_281_611_9;
    e[11] -= 0.220_588_235_294_117_64e-1;
    e
}

/// The dense output's polynomials `d_k(s)` in DOP853's seventh-order interpolant (`k >= 3`,
/// over every stage).
const DOP853_D: [[Real; MAX_STAGES]; 4] = [
    [
        -0.842_893_827_610_901_3e1,
        0.0,
        0.0,
        0.0,
        0.0,
        0.566_714_953_519_377_8,
        -0.306_894_994_594_989_17e1,
        0.238_466_765_651_206_98e1,
        0.211_703_458_244_502_83e1,
        -0.871_391_583_777_973,
        0.224_043_743_026_078_83e1,
        0.631_578_778_769_468_8,
        -0.889_903_364_513_333_1e-1,
        0.181_485_055_208_547_27e2,
        -0.919_463_239_247_835_5e1,
        -0.443_603_638_759_489_4e1,
    ],
    [
        0.104_275_086_425_791_35e2,
        0.0,
        0.0,
        0.0,
        0.0,
        0.242_283_491_775_258_2e3,
        0.165_200_451_717_270_28e3,
        -0.374_546_754_722_690_2e3,
        -0.221_136_668_531_253_06e2,
        0.773_343_266_847_226_4e1,
        -0.306_740_847_310_893_98e2,
        -0.933_213_052_643_022_8e1,
        0.156_972_381_217_708_44e2,
        -0.311_394_032_195_651_8e2,
        -0.935_292_435_884_447_8e1,
        0.358_168_414_863_940_8e2,
    ],
    [
        0.199_850_532_420_024_34e2,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.387_037_308_749_351_8e3,
        -0.189_178_138_195_167_57e3,
        0.527_808_159_205_423_6e3,
        -0.115_739_025_399_596_3e2,
        0.688_123_269_469_63e1,
        -0.100_060_509_669_108_38e1,
        0.777_713_779_805_344_3,
        -0.277_820_575_235_350_84e1,
        -0.601_966_952_312_641_2e2,
        0.843_204_055_066_771_6e2,
        0.119_922_911_361_827_9e2,
    ],
    [
        -0.256_939_334_627_037_5e2,
        0.0,
        0.0,
        0.0,
        0.0,
        -0.154_189_748_690_236_43e3,
        -0.231_529_379_176_045_5e3,
        0.357_639_117_910_614_1e3,
        0.934_053_241_836_243_1e2,
        -0.374_583_231_364_516_3e2,
        0.104_099_649_508_962_3e3,
        0.298_402_934_266_605_03e2,
        -0.435_334_565_900_111_4e2,
        0.963_245_539_591_882_8e2,
        -0.391_772_616_756_154_4e2,
        -0.149_726_836_257_985_6e3,
    ],
];

/// DOP853's interpolant, `y(s) = y + sum_r p_r(s) F_r` with `F_0 = h sum b k`,
/// `F_1 = h k_0 - F_0`, `F_2 = 2 F_0 - h (k_0 + k_12)`, `F_r = h sum d_r k` (r >= 3) and
/// `p_r(s) = s^ceil((r+1)/2) (1 - s)^floor((r+1)/2)`, written as weights on the stages.
fn dop853_weights(s: Real, w: &mut [Real; MAX_STAGES]) {
    let q = 1.0 - s;
    let p = [
        s,
        s * q,
        s * s * q,
        s * s * q * q,
        s * s * s * q * q,
        s * s * s * q * q * q,
        s * s * s * s * q * q * q,
    ];
    let b = &DOP853_A[12];
    for (i, wi) in w.iter_mut().enumerate() {
        // F_0 and the parts of F_1, F_2 that are multiples of it.
        *wi = b[i] * (p[0] - p[1] + 2.0 * p[2]);
        for (r, d) in DOP853_D.iter().enumerate() {
            *wi += p[r + 3] * d[i];
        }
    }
    w[0] += p[1] - p[2];
    w[12] -= p[2];
}

/// `v` padded with zeros to [`MAX_STAGES`].
const fn pad<const N: usize>(v: [Real; N]) -> [Real; MAX_STAGES] {
    let mut out = [0.0; MAX_STAGES];
    let mut i = 0;
    while i < N {
        out[i] = v[i];
        i += 1;
    }
    out
}

/// The lower-triangular rows `a`, padded to a square of [`MAX_STAGES`].
const fn rows(a: &[&[Real]]) -> [[Real; MAX_STAGES]; MAX_STAGES] {
    let mut out = [[0.0; MAX_STAGES]; MAX_STAGES];
    let mut i = 0;
    while i < a.len() {
        let mut j = 0;
        while j < a[i].len() {
            out[i][j] = a[i][j];
            j += 1;
        }
        i += 1;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows sum to the nodes, the weights to one, the error weights to zero: the
    /// transcription's first check (to rounding of the published 16-17 digits).
    #[test]
    fn the_tableaus_are_consistent() {
        for t in [&TSIT5, &DOP853] {
            for i in 0..t.dense_stages {
                let sum: Real = t.a[i].iter().sum();
                assert!(
                    (sum - t.c[i]).abs() < 1e-14,
                    "{} row {i}: {sum} vs {}",
                    t.name,
                    t.c[i]
                );
            }
            let b: Real = t.b.iter().sum();
            assert!((b - 1.0).abs() < 1e-14, "{}: sum b = {b}", t.name);
            let e: Real = t.e.iter().sum();
            assert!(e.abs() < 1e-14, "{}: sum e = {e}", t.name);
            if let Some(e3) = t.e_low {
                assert!(e3.iter().sum::<Real>().abs() < 1e-14);
            }
            // The sums keep every nonzero weight, in order, and only those.
            let rows = (0..t.dense_stages).map(|s| (&t.sums.a[s], &t.a[s][..s]));
            let last = if t.e[t.stages] != 0.0 {
                t.stages + 1
            } else {
                t.stages
            };
            let mut sums: Vec<(&Terms, &[Real])> = rows.collect();
            sums.push((&t.sums.b, &t.b[..t.stages]));
            sums.push((&t.sums.e, &t.e[..last]));
            if let (Some(terms), Some(e3)) = (&t.sums.e_low, &t.e_low) {
                sums.push((terms, &e3[..last]));
            }
            for (terms, row) in sums {
                let nonzero: Vec<(usize, Real)> = row
                    .iter()
                    .copied()
                    .enumerate()
                    .filter(|(_, w)| *w != 0.0)
                    .collect();
                assert_eq!(terms.iter().collect::<Vec<_>>(), nonzero, "{}", t.name);
            }
            // The dense output starts at the step's start and ends at its solution.
            let mut w = [0.0; MAX_STAGES];
            (t.weights)(0.0, &mut w);
            assert!(w.iter().all(|&x| x == 0.0));
            (t.weights)(1.0, &mut w);
            for (i, (wi, bi)) in w.iter().zip(&t.b).take(t.dense_stages).enumerate() {
                assert!((wi - bi).abs() < 1e-13, "{} w_{i}(1) = {wi}", t.name);
            }
        }
    }
}
