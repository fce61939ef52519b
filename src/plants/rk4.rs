//! Classic fixed-step fourth-order Runge–Kutta (plants.md §0.1): the input is held over the step.

/// One step of x' = f(x) from `x` over `dt`.
pub fn step<const N: usize>(f: impl Fn(&[f64; N]) -> [f64; N], x: &[f64; N], dt: f64) -> [f64; N] {
    let add = |a: &[f64; N], k: &[f64; N], h: f64| -> [f64; N] {
        std::array::from_fn(|i| a[i] + h * k[i])
    };
    let k1 = f(x);
    let k2 = f(&add(x, &k1, dt / 2.0));
    let k3 = f(&add(x, &k2, dt / 2.0));
    let k4 = f(&add(x, &k3, dt));
    std::array::from_fn(|i| x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_exponential_decay_to_fourth_order() {
        let mut x = [1.0];
        for _ in 0..100 {
            x = step(|x| [-x[0]], &x, 0.01);
        }
        assert!((x[0] - (-1.0f64).exp()).abs() < 1e-10);
    }
}
