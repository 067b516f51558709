//! K0(k r) and K1(k r) for one complex wave number k (Re k > 0) and many distances r: the
//! Bessel functions of the Laplace-domain kernels ([`crate::kernels`]), two pairs per
//! quadrature point. The general-order Amos routine (`complex_bessel`) took a quarter of every
//! assembly; here it is called 30 times per Laplace parameter, to tabulate.
//!
//! Write z = x e^{iφ}, x = |k| r. Two regions, each good to a few ulps (tests: below 1e-14 of
//! Amos over the right half-plane, 5e-15 of mpmath):
//! - x (1 + cos φ) <= 4, i.e. |z| + Re z <= 4: the ascending series (Abramowitz & Stegun
//!   9.6.13, 9.6.11), K0 = -(ln(z/2) + γ) I0(z) + Σ_k (z²/4)^k / (k!)² H_k,
//!   K1 = 1/z + z f, f = Σ_k (z²/4)^k / (2 k! (k+1)!) [ln(z/2) + γ - (H_k + H_{k+1}) / 2],
//!   H_k the harmonic numbers. Its terms grow like e^|z| and K0 is of size e^-Re z: the bound
//!   keeps the cancellation below a factor 40.
//! - beyond: g_ν(u) = sqrt(2z/π) e^z K_ν(z) as a function of u = 1/x, which tends to 1 with an
//!   asymptotic series in u as x grows (A&S 9.7.2) and is as smooth as that suggests on
//!   0 < u <= 1/x0: two Chebyshev expansions of degree 14, on the halves of that interval,
//!   from Amos at their nodes. φ is the same for k1 = s / c_p and k2 = s / c_s, so one
//!   [`RayBessel`] serves both waves of a Laplace parameter.

use complex_bessel::{Scaling, besselk_seq_into};
use num_complex::Complex64 as C64;
use std::f64::consts::{FRAC_PI_2, PI};

/// Euler-Mascheroni constant.
const EULER_GAMMA: f64 = 0.577_215_664_901_532_9;

/// The series region: |z| + Re z at most this.
const SERIES_REACH: f64 = 4.0;

/// Chebyshev nodes (and terms) per half of the u interval.
const NODES: usize = 15;

/// K0, K1 and f = K1/z - 1/z² on the ray of one wave number's direction.
#[derive(Debug, Clone)]
pub struct RayBessel {
    /// e^{iφ}.
    dir: C64,
    /// e^{-iφ/2} sqrt(π/2): sqrt(π / (2z)) = this / sqrt(x).
    root: C64,
    /// x0: the series below, the expansions above.
    x0: f64,
    /// Chebyshev coefficients of g_0 and g_1 on u in [0, u0/2] and [u0/2, u0], u0 = 1/x0.
    coef: [[[C64; NODES]; 2]; 2],
}

impl RayBessel {
    /// The table for direction `k / |k|` of a wave number with Re k > 0; None if the Amos
    /// routine fails at a node (it does not for Re k > 0).
    pub fn new(k: C64) -> Option<Self> {
        let dir = k / k.norm();
        let x0 = SERIES_REACH / (1.0 + dir.re);
        let u0 = 1.0 / x0;
        let mut coef = [[[C64::new(0.0, 0.0); NODES]; 2]; 2];
        for (half, c) in coef.iter_mut().enumerate() {
            let (a, b) = (0.5 * u0 * half as f64, 0.5 * u0 * (half + 1) as f64);
            // g_0, g_1 at the Chebyshev nodes t_m = cos(π (m + 1/2) / NODES) of [a, b].
            let mut vals = [[C64::new(0.0, 0.0); 2]; NODES];
            for (m, v) in vals.iter_mut().enumerate() {
                let t = (PI * (m as f64 + 0.5) / NODES as f64).cos();
                let z = dir / (0.5 * (a + b) + 0.5 * (b - a) * t);
                let mut kk = [C64::new(0.0, 0.0); 2];
                besselk_seq_into(0.0, z, Scaling::Exponential, &mut kk).ok()?;
                let scale = (z * (2.0 / PI)).sqrt();
                *v = [kk[0] * scale, kk[1] * scale];
            }
            for (nu, cn) in c.iter_mut().enumerate() {
                for (j, cj) in cn.iter_mut().enumerate() {
                    let sum: C64 = (vals.iter().enumerate())
                        .map(|(m, v)| v[nu] * (PI * j as f64 * (m as f64 + 0.5) / NODES as f64).cos())
                        .sum();
                    *cj = sum * ((if j == 0 { 1.0 } else { 2.0 }) / NODES as f64);
                }
            }
        }
        let root = C64::from_polar(FRAC_PI_2.sqrt(), -0.5 * dir.im.atan2(dir.re));
        Some(Self { dir, root, x0, coef })
    }

    /// K0(z), K1(z) and f(z) at z = x e^{iφ}, x > 0. Values whose e^-z underflows are zero.
    pub fn k0_k1_f(&self, x: f64) -> (C64, C64, C64) {
        if x <= self.x0 {
            return series(self.dir * x);
        }
        let u = 1.0 / x;
        let u0 = 1.0 / self.x0;
        let (half, a) = if u < 0.5 * u0 { (0, 0.0) } else { (1, 0.5 * u0) };
        let t = 4.0 * (u - a) / u0 - 1.0;
        let [g0, g1] = clenshaw_pair(&self.coef[half], t);
        // sqrt(π / 2z) e^-z, with e^-z = e^{-x cos φ} (cos(x sin φ) - i sin(x sin φ)).
        let (sin, cos) = (x * self.dir.im).sin_cos();
        let front = self.root * (u.sqrt() * (-x * self.dir.re).exp()) * C64::new(cos, -sin);
        let (k0, k1) = (g0 * front, g1 * front);
        // 1 / z = e^{-iφ} / x: no complex division.
        let w = self.dir.conj() * u;
        (k0, k1, k1 * w - w * w)
    }
}

/// Σ_j c_j T_j(t) for the two series `c` at once: each is the same recurrence, with the same
/// rounding, as alone, and the two interleaved chains of dependent steps keep the core busy
/// (one chain left it waiting on each step's latency: a fifth of a Radau assembly).
fn clenshaw_pair(c: &[[C64; NODES]; 2], t: f64) -> [C64; 2] {
    let zero = C64::new(0.0, 0.0);
    let (mut b1, mut b2) = ([zero; 2], [zero; 2]);
    for j in (1..NODES).rev() {
        for nu in 0..2 {
            let b0 = b1[nu] * (2.0 * t) - b2[nu] + c[nu][j];
            b2[nu] = b1[nu];
            b1[nu] = b0;
        }
    }
    [0, 1].map(|nu| b1[nu] * t - b2[nu] + c[nu][0])
}

/// The ascending series of K0, K1 and f for |z| + Re z <= [`SERIES_REACH`] (|z²/4| <= 4, so
/// at most about 20 terms).
fn series(z: C64) -> (C64, C64, C64) {
    let half = z * 0.5;
    let q = half * half;
    let ln = half.ln() + EULER_GAMMA;
    let zero = C64::new(0.0, 0.0);
    let (mut t, mut i0, mut harmonic_sum, mut f) = (C64::new(1.0, 0.0), zero, zero, zero);
    let mut h_k = 0.0;
    for k in 0..40 {
        let kf = k as f64;
        let h_next = h_k + 1.0 / (kf + 1.0);
        i0 += t;
        harmonic_sum += t * h_k;
        f += t * ((ln - 0.5 * (h_k + h_next)) / (2.0 * (kf + 1.0)));
        t *= q / ((kf + 1.0) * (kf + 1.0));
        h_k = h_next;
        if t.norm_sqr() < 1e-38 * i0.norm_sqr() {
            break;
        }
    }
    (harmonic_sum - ln * i0, z.inv() + z * f, f)
}

/// K0(z), K1(z) and f(z) at one z, without a table: the series where it holds, else Amos;
/// None where Amos fails (Re z <= 0, z not finite).
pub fn k0_k1_f_at(z: C64) -> Option<(C64, C64, C64)> {
    if z.norm() + z.re <= SERIES_REACH {
        return Some(series(z));
    }
    let (k0, k1) = amos_k0_k1(z)?;
    Some((k0, k1, k1 / z - (z * z).inv()))
}

/// K0(z), K1(z) by the Amos routine, unscaled: the tests' reference and [`k0_k1_f_at`]'s.
pub fn amos_k0_k1(z: C64) -> Option<(C64, C64)> {
    let mut k = [C64::new(0.0, 0.0); 2];
    besselk_seq_into(0.0, z, Scaling::Exponential, &mut k).ok()?;
    let decay = (-z).exp();
    Some((k[0] * decay, k[1] * decay))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// (z, K0(z), K1(z)) from mpmath at 30 digits (`mp.besselk(0, z)`, `mp.besselk(1, z)`),
    /// in both regions and up to the imaginary axis.
    #[rustfmt::skip]
    const MPMATH: [(f64, f64, f64, f64, f64, f64); 62] = [
        (0.001, 0.0, 7.023688800562382, 0.0, 999.9962381560856, 0.0),
        (0.0008253356149096784, 0.0005646424733950354, 7.023687661307603, -0.5999981847561398, 825.3323407336837, -564.6443498914233),
        (0.00036235775447667363, -0.0009320390859672264, 7.0236855181254425, 1.199998423855769, 362.3558321205928, 932.0423747374937),
        (7.07372016677029e-05, 0.0009974949866040546, 7.023684861713243, -1.4999993456771872, 70.73618744438855, -997.4986859705965),
        (2.6794896585028633e-11, 0.0009999999999999996, 7.023684788719005, -1.5707959073008422, -0.0007586032560383696, -1000.0037618428589),
        (0.1, 0.0, 2.4270690247020164, 0.0, 9.853844780870606, 0.0),
        (0.08253356149096784, 0.05646424733950354, 2.4230075989354942, -0.5925732325238965, 8.115994767163388, -5.704292423884904),
        (0.036235775447667366, -0.09320390859672263, 2.4142396859904225, 1.192021375712343, 3.5150165498185633, 9.434623707093312),
        (0.007073720166770291, 0.09974949866040544, 2.4105902667270485, -1.4950854352272744, 0.622377409478652, -10.115000578183881),
        (2.6794896585028634e-09, 0.09999999999999998, 2.409976438178096, -1.566871762480218, -0.07844141707156772, -10.145696652409235),
        (0.9, 0.0, 0.4867303081629005, 0.0, 0.7165335787760191, 0.0),
        (0.7428020534187105, 0.5081782260555319, 0.4148054632580156, -0.3971600118946085, 0.4880905425203759, -0.6605869525846244),
        (0.32612197902900625, -0.8388351773705037, 0.19285363676682596, 0.872208108325394, -0.13625505902402305, 1.159294912279171),
        (0.06366348150093262, 0.8977454879436491, 0.03168109350280903, -1.1835812613835122, -0.5398427658291934, -1.3351182612314132),
        (2.411540692652577e-08, 0.8999999999999997, -0.008840908011128036, -1.2684553828159797, -0.6376640188821324, -1.3715040150462066),
        (1.5, 0.0, 0.21380556264752573, 0.0, 0.2773878004568438, 0.0),
        (1.2380034223645175, 0.8469637100925531, 0.12306746445688853, -0.2511866999748325, 0.11514297960458005, -0.3346772546925845),
        (0.5435366317150104, -1.3980586289508394, -0.20545343266907662, 0.5334156073130406, -0.38039282929328117, 0.5511603671605076),
        (0.10610580250155435, 1.4962424799060816, -0.5110955144803617, -0.7394532057422163, -0.7695508524546527, -0.6261019861262194),
        (4.019234487754295e-08, 1.4999999999999996, -0.6007493294634249, -0.8039770006840771, -0.8764045757106392, -0.6476528679259165),
        (1.99, 0.0, 0.1153017675517768, 0.0, 0.14171756162240132, 0.0),
        (1.64241787367026, 1.1236385220561205, 0.028260058435973495, -0.16172870151669472, 0.014031966002770515, -0.19686182163296354),
        (0.7210919314085805, -1.8547577810747804, -0.3114902100657898, 0.2813673829731733, -0.40354270725276026, 0.24422107572565308),
        (0.14076703131872878, 1.9850150233420683, -0.6798832356069098, -0.3389663070328149, -0.7881622301349422, -0.19132871648172628),
        (5.332184420420698e-08, 1.9899999999999993, -0.7999705813607946, -0.36075093486823706, -0.9068984171270308, -0.17699954751134336),
        (2.01, 0.0, 0.11250436099872804, 0.0, 0.1380408773192077, 0.0),
        (1.6589245859684532, 1.134931371524021, 0.025849398268025035, -0.15865955864933426, 0.011648156565289579, -0.19257587693931255),
        (0.7283390864981139, -1.8733985627941245, -0.313026688105427, 0.2721226156373728, -0.4024082991094189, 0.23400340416730944),
        (0.14218177535208282, 2.0049649230741493, -0.6824279630193444, -0.3230050180684804, -0.7859308181067923, -0.17543710406909843),
        (5.3857742135907544e-08, 2.009999999999999, -0.803333209586013, -0.3426328011353907, -0.9048730273511384, -0.15928444291362767),
        (3.0, 0.0, 0.03473950438627925, 0.0, 0.040156431128194184, 0.0),
        (2.476006844729035, 1.6939274201851062, -0.023188412892670606, -0.05418237565242893, -0.03083120949302884, -0.05939606100153259),
        (1.0870732634300209, -2.796117257901679, -0.23375690253992834, -0.05241956914952096, -0.24180270450255043, -0.08995463475530455),
        (0.2122116050031087, 2.9924849598121632, -0.49098641722031305, 0.3091642251201338, -0.4525885542757884, 0.39546518281305404),
        (8.03846897550859e-08, 2.999999999999999, -0.5919545686684248, 0.4084886145398083, -0.5325925327006852, 0.5099973467602102),
        (4.5, 0.0, 0.006399857243233975, 0.0, 0.00707809490896809, 0.0),
        (3.7140102670935526, 2.540891130277659, -0.013404515422375474, -0.004353970907551551, -0.014855172492212144, -0.003964958364831189),
        (1.6306098951450312, -4.194175886852518, 0.006639746677766865, -0.1141441471562745, 0.018247637474934755, -0.1184708109010144),
        (0.3183174075046631, 4.488727439718245, 0.2049254044514971, 0.3754432099311756, 0.24854047146861444, 0.3581463613053844),
        (1.2057703463262884e-07, 4.499999999999998, 0.3058418686004971, 0.5035069386859687, 0.36294882818659024, 0.4728054384667108),
        (8.0, 0.0, 0.0001464707052228154, 0.0, 0.00015536921180500115, 0.0),
        (6.602684919277427, 4.517139787160283, 5.7338836942082186e-05, 0.0005909219924232067, 8.015534215892689e-05, 0.0006190369831228656),
        (2.898862035813389, -7.45631268773781, -0.0045444532637775705, 0.023827210611706902, -0.0060079332535285385, 0.02413762330554119),
        (0.5658976133416233, 7.979959892832436, -0.19040944510585944, -0.1637131915422503, -0.20172815065066813, -0.1529616098722049),
        (2.1435917268022906e-07, 7.999999999999997, -0.3511066554842377, -0.2696284041217897, -0.3685658298551035, -0.24828074477730688),
        (20.0, 0.0, 5.741237815336525e-10, 0.0, 5.883057969557038e-10, 0.0),
        (16.506712298193566, 11.292849467900707, 1.057843616096564e-08, 1.566720855728662e-08, 1.1012299941175043e-08, 1.5842261557892107e-08),
        (7.247155089533472, -18.640781719344524, 0.00018450607776673288, 7.487530228989357e-05, 0.0001844890075068913, 7.982896457285109e-05),
        (1.4147440333540582, 19.94989973208109, -0.01837203898261051, -0.06553006821539598, -0.02004041813789026, -0.0652088699935826),
        (5.358979317005726e-07, 19.999999999999993, -0.09839556311721254, -0.26236158990493325, -0.10498116626738645, -0.25998489809643216),
        (60.0, 0.0, 1.4138978405591078e-27, 0.0, 1.4256320265171043e-27, 0.0),
        (49.5201368945807, 33.87854840370212, -4.674705633459114e-23, -1.8678482709316303e-23, -4.715527400173664e-23, -1.8588237780936444e-23),
        (21.741465268600418, -55.92234515803358, 5.838204071738543e-11, -1.6498777385549785e-12, 5.857257388589759e-11, -1.202831660739188e-12),
        (4.244232100062175, 59.849699196243265, -0.0014293012194222484, 0.0018286387402163939, -0.001415002199348152, 0.0018416524911700697),
        (1.607693795101718e-06, 59.99999999999998, -0.0743911504938828, 0.14368334186479498, -0.07319645431035077, 0.1443082119819707),
        (300.0, 0.0, 3.7236948548891435e-132, 0.0, 3.7298958583323724e-132, 0.0),
        (247.6006844729035, 169.3927420185106, 2.1245615153832448e-109, -9.887211007370314e-111, 2.1273899863134978e-109, -1.0100468675139967e-110),
        (108.70732634300208, -279.6117257901679, -3.649159164140762e-49, -2.5482492528444936e-49, -3.6474106707747564e-49, -2.555455982661948e-49),
        (21.221160500310873, 299.2484959812163, -1.0562036263573955e-12, 4.3967121291131894e-11, -9.83243443511447e-13, 4.397412093799981e-11),
        (8.038468975508589e-06, 299.9999999999999, 0.05000101282830462, 0.05230482790416421, 0.05008825674620959, 0.05222156576093423),
        (212.21160500310873, 2992.484959812163, -1.2013899502902813e-94, -1.0178471758914913e-94, -1.201573344878219e-94, -1.017659462114045e-94),
        (8.03846897550859e-05, -2999.999999999999, -0.01933224573881529, -0.012238417836313643, -0.01933020627115561, -0.012241640047213247),
    ];

    fn rel(a: C64, b: C64) -> f64 {
        (a - b).norm() / b.norm()
    }

    fn at(z: C64) -> (C64, C64, C64) {
        RayBessel::new(z).unwrap().k0_k1_f(z.norm())
    }

    #[test]
    fn k0_k1_match_mpmath_to_a_few_ulps() {
        let mut worst: f64 = 0.0;
        for &(zr, zi, k0r, k0i, k1r, k1i) in &MPMATH {
            let z = C64::new(zr, zi);
            let (k0, k1, _) = at(z);
            let (e0, e1) = (rel(k0, C64::new(k0r, k0i)), rel(k1, C64::new(k1r, k1i)));
            worst = worst.max(e0).max(e1);
            assert!(e0 < 5e-15 && e1 < 5e-15, "z = {z}: K0 off by {e0:e}, K1 by {e1:e}");
        }
        eprintln!("largest relative error against mpmath: {worst:.2e}");
    }

    #[test]
    fn k0_k1_match_the_amos_routine_over_the_right_half_plane() {
        // |z| from 1e-3 to 3e3 (60 radii), arg z from -(π/2 - 1e-9) to π/2 - 1e-9 (61 angles),
        // wherever e^-z does not underflow; one table per angle, as the kernels use it.
        let mut worst: (f64, C64) = (0.0, C64::new(0.0, 0.0));
        for j in 0..61 {
            let arg = (FRAC_PI_2 - 1e-9) * (j as f64 / 30.0 - 1.0);
            let ray = RayBessel::new(C64::from_polar(1.0, arg)).unwrap();
            for i in 0..60 {
                let x = 1e-3 * 10f64.powf(6.5 * i as f64 / 59.0);
                let z = C64::from_polar(x, arg);
                if z.re > 600.0 {
                    continue;
                }
                let (k0, k1, _) = ray.k0_k1_f(x);
                let (a0, a1) = amos_k0_k1(z).unwrap();
                let e = rel(k0, a0).max(rel(k1, a1));
                if e > worst.0 {
                    worst = (e, z);
                }
            }
        }
        eprintln!("largest relative difference from Amos: {:.2e} at z = {}", worst.0, worst.1);
        assert!(worst.0 < 1e-14, "{worst:?}");
    }

    #[test]
    fn the_series_and_the_expansions_agree_where_they_meet() {
        for arg in [0.0f64, 0.7, -1.4, 1.5, -(FRAC_PI_2 - 1e-6)] {
            let ray = RayBessel::new(C64::from_polar(3.0, arg)).unwrap();
            let (below, above) = (ray.k0_k1_f(ray.x0), ray.k0_k1_f(ray.x0 * (1.0 + 1e-15)));
            for (b, a) in [(below.0, above.0), (below.1, above.1), (below.2, above.2)] {
                assert!(rel(b, a) < 1e-14, "arg {arg}: {b} vs {a}");
            }
        }
    }

    #[test]
    fn f_is_k1_over_z_less_its_pole_and_the_table_free_path_agrees() {
        // The series gives f without the cancellation of K1/z - 1/z² at small |z|.
        for z in [C64::new(1e-3, 2e-3), C64::new(0.5, -0.2), C64::new(1.9, 0.3), C64::new(0.2, 3.9)] {
            let (_, k1, f) = at(z);
            let direct = k1 / z - (z * z).inv();
            let tol = if z.norm() < 0.1 { 1e-9 } else { 1e-13 };
            assert!(rel(f, direct) < tol, "z = {z}: {f} vs {direct}");
        }
        // The table-free evaluation (the kernels' fallback) gives the same functions.
        for z in [C64::new(0.3, 0.1), C64::new(2.5, -1.0), C64::new(0.01, 40.0), C64::new(30.0, 5.0)] {
            let ((k0, k1, f), (a0, a1, af)) = (at(z), k0_k1_f_at(z).unwrap());
            assert!(rel(k0, a0) < 1e-14 && rel(k1, a1) < 1e-14 && rel(f, af) < 1e-13, "z = {z}");
        }
        assert!(k0_k1_f_at(C64::new(f64::NAN, 0.0)).is_none());
    }
}
