//! The torque-free asymmetric top's closed form (Landau & Lifshitz, Mechanics, section 37): the
//! period of its body-frame angular velocity `Omega(t)` (the Dzhanibekov flip period near the
//! intermediate axis), from Jacobi's elliptic solution.
//!
//! With principal moments `I1 < I2 < I3` (relabelled so that `M^2 > 2 E I2`, i.e. swapping `I1`
//! and `I3` when `M^2 < 2 E I2`), energy `2E = sum I_i w_i^2` and `M^2 = sum (I_i w_i)^2`:
//! `lambda = sqrt((I3 - I2)(M^2 - 2E I1) / (I1 I2 I3))`,
//! `k^2 = (I2 - I1)(2E I3 - M^2) / ((I3 - I2)(M^2 - 2E I1))`, and the period is
//! `T = 4 K(k) / lambda`, `K` the complete elliptic integral of the first kind (computed by the
//! arithmetic-geometric mean, `K(k) = pi / (2 AGM(1, sqrt(1 - k^2)))`).
//! Checked against a run of the quaternion layout in tests/rigid_dynamics.rs (to 1e-5).

/// The complete elliptic integral of the first kind `K(k)` by the arithmetic-geometric mean.
pub fn elliptic_k(k: f64) -> f64 {
    let (mut a, mut b) = (1.0, (1.0 - k * k).sqrt());
    for _ in 0..40 {
        let (an, bn) = (0.5 * (a + b), (a * b).sqrt());
        a = an;
        b = bn;
    }
    std::f64::consts::PI / (2.0 * a)
}

/// The period (s) of `Omega(t)` of a free top with principal moments `j` (kg m^2) spinning at
/// body-frame `w` (rad/s): `T = 4 K(k) / lambda`.
pub fn flip_period(j: [f64; 3], w: [f64; 3]) -> f64 {
    let mut p: Vec<(f64, f64)> = (0..3).map(|i| (j[i], w[i])).collect();
    p.sort_by(|a, b| a.0.total_cmp(&b.0));
    let e2: f64 = p.iter().map(|(i, w)| i * w * w).sum();
    let m2: f64 = p.iter().map(|(i, w)| (i * w).powi(2)).sum();
    let (mut i1, i2, mut i3) = (p[0].0, p[1].0, p[2].0);
    if m2 < e2 * i2 {
        std::mem::swap(&mut i1, &mut i3);
    }
    let lambda = ((i3 - i2) * (m2 - e2 * i1) / (i1 * i2 * i3)).sqrt();
    let k2 = (i2 - i1) * (e2 * i3 - m2) / ((i3 - i2) * (m2 - e2 * i1));
    4.0 * elliptic_k(k2.sqrt()) / lambda
}
