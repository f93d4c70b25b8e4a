//! Nonlinear least squares: a coarse scan for the start, then Levenberg-Marquardt
//! (Marquardt's diagonal scaling, forward-difference Jacobian) inside box bounds.
//!
//! Written on nalgebra rather than taken from the `levenberg-marquardt` crate because
//! every effect parameter has physical bounds (a delay is not negative, a mass is
//! positive) and that crate has none; with 1-3 parameters the solver is a few lines,
//! the cost is all in the residual evaluations (one replay each).

use super::candidates::{Param, Scale};
use nalgebra::{DMatrix, DVector};

/// Map between a parameter's value and the unit search coordinate z in [0, 1].
fn to_z(p: &Param, v: f64) -> f64 {
    let v = v.clamp(p.lo, p.hi);
    match p.scale {
        Scale::Linear => (v - p.lo) / (p.hi - p.lo),
        Scale::Log => (v.ln() - p.lo.ln()) / (p.hi.ln() - p.lo.ln()),
    }
}

fn from_z(p: &Param, z: f64) -> f64 {
    let z = z.clamp(0.0, 1.0);
    match p.scale {
        Scale::Linear => p.lo + z * (p.hi - p.lo),
        Scale::Log => (p.lo.ln() + z * (p.hi.ln() - p.lo.ln())).exp(),
    }
}

/// Result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    pub values: Vec<f64>,
    /// Sum of squared residuals at `values`.
    pub cost: f64,
    /// Residual evaluations spent.
    pub evaluations: usize,
}

/// Limits of the search.
#[derive(Debug, Clone, Copy)]
pub struct Budget {
    pub max_iterations: usize,
    /// Whether to scan the parameters marked `scan` before the descent.
    pub scan: bool,
    /// Descents from other local minima of the scan besides its best.
    pub extra_starts: usize,
    /// Whether to refine the scan's best by parabolic steps along each scanned
    /// parameter: right where the profile is one valley, meaningless across many.
    pub parabolic: bool,
    /// The points the scan tries.
    pub grid: Grid,
}

/// The points a scan tries along a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Grid {
    /// A grid over the parameter's box.
    Box,
    /// The start, and for a linear parameter the points within two typical
    /// deviations of neutral ([`NEAR_NEUTRAL`]).
    Near,
}

impl Default for Budget {
    fn default() -> Self {
        Self {
            max_iterations: 10,
            scan: true,
            extra_starts: EXTRA_STARTS,
            parabolic: false,
            grid: Grid::Box,
        }
    }
}

fn sum_sq(r: &[f64]) -> f64 {
    let s: f64 = r.iter().map(|v| v * v).sum();
    if s.is_finite() {
        s
    } else {
        f64::INFINITY
    }
}

/// Starts the descent tries besides the scan's best: the next-best local minima of
/// the first scanned parameter's profile. A whole-run replay of an oscillating rod
/// makes anything that moves its frequency a many-valleyed cost; descending from
/// the two deepest valleys of the scan finds the right one far more often.
pub const EXTRA_STARTS: usize = 1;

/// Finite-difference step of the Jacobian, in units of a parameter's range.
pub const FD_STEP: f64 = 1e-2;

/// Minimise `sum residuals(values)^2` over the box of `params`, starting at `start`.
pub fn fit(
    params: &[Param],
    start: &[f64],
    budget: Budget,
    residuals: &(dyn Fn(&[f64]) -> Vec<f64> + Sync),
) -> FitResult {
    let mut evals = 0;
    let mut eval = |z: &[f64]| {
        evals += 1;
        let v: Vec<f64> = params.iter().zip(z).map(|(p, &z)| from_z(p, z)).collect();
        residuals(&v)
    };
    let z0: Vec<f64> = params.iter().zip(start).map(|(p, &v)| to_z(p, v)).collect();
    let starts = if budget.scan {
        scan(params, z0, budget, &mut eval)
    } else {
        let r = eval(&z0);
        vec![(sum_sq(&r), z0, r)]
    };
    let mut best: Option<(f64, Vec<f64>)> = None;
    for (cost, z, r) in starts {
        let (c, z) = descend(z, r, cost, budget.max_iterations, &mut eval);
        if best.as_ref().is_none_or(|(bc, _)| c < *bc) {
            best = Some((c, z));
        }
    }
    let (cost, z) = best.unwrap_or((f64::INFINITY, vec![0.5; params.len()]));
    FitResult {
        values: params.iter().zip(&z).map(|(p, &z)| from_z(p, z)).collect(),
        cost,
        evaluations: evals,
    }
}

type Point = (f64, Vec<f64>, Vec<f64>);

/// Parabolic steps along a scanned parameter's profile before the descent.
pub const PARABOLIC_STEPS: usize = 3;

/// The vertex of the parabola through the lowest point of `line` (coordinate,
/// cost, residuals; sorted by coordinate) and its neighbours, when it is a minimum
/// and at least a finite-difference step from every point already evaluated.
fn parabolic_vertex(line: &[(f64, f64, Vec<f64>)]) -> Option<f64> {
    let k = (0..line.len()).min_by(|&a, &b| line[a].1.total_cmp(&line[b].1))?;
    if k == 0 || k + 1 >= line.len() {
        return None;
    }
    let ((a, fa, _), (b, fb, _), (c, fc, _)) = (&line[k - 1], &line[k], &line[k + 1]);
    let (p, q) = ((b - a) * (fb - fc), (b - c) * (fb - fa));
    let den = p - q;
    if den == 0.0 || !den.is_finite() || !fa.is_finite() || !fc.is_finite() {
        return None;
    }
    let x = (b - 0.5 * ((b - a) * p - (b - c) * q) / den).clamp(*a, *c);
    // A minimum: the lowest point lies below the chord through its neighbours.
    let chord = fa + (fc - fa) * (b - a) / (c - a);
    let fresh = line.iter().all(|pt| (pt.0 - x).abs() > FD_STEP);
    (*fb < chord && fresh).then_some(x)
}

/// Multiples of a parameter's typical deviation from neutral that a [`Grid::Near`]
/// scan tries. A later round screens each effect on top of those already chosen
/// from its first-round value, which was fitted to the chosen effect's residual
/// and can lie outside the effect's own valley; a closed loop through a
/// stick-slip cart makes that valley narrow (an independent simulator's run with
/// a 7 ms lag behind a 0.01 rad encoder offset, tests/data/edge/
/// inverted_lag_offset_e08: first-round lag 4.2 ms, the joint valley at 7 ms).
/// The first round keeps the box's grid: tried near neutral on a clean
/// simulated run with 5 cm reversals, a 0.94 force gain matched a few sticks and
/// took 29 % of the held-out error, a false effect.
pub const NEAR_NEUTRAL: [f64; 6] = [-2.0, -1.0, -0.5, 0.5, 1.0, 2.0];

/// The points a scan of `p` tries (unit-box coordinates, ascending), `at` the
/// current one: the box's grid, or `at` and (linear parameters) the points of
/// [`NEAR_NEUTRAL`] inside the box.
fn scan_points(p: &Param, grid: Grid, at: f64) -> Vec<f64> {
    let cell = 1.0 / p.scan.max(1) as f64;
    let mut z: Vec<f64> = match grid {
        Grid::Box => (0..p.scan).map(|j| (j as f64 + 0.5) * cell).collect(),
        Grid::Near => vec![at],
    };
    if p.scale == Scale::Linear && grid == Grid::Near {
        for k in NEAR_NEUTRAL {
            let v = p.neutral + k * p.typical;
            let zi = to_z(p, v);
            // A point within an eighth of the box grid's cell of another adds
            // nothing but a replay.
            let fresh = z.iter().all(|q| (q - zi).abs() > 0.125 * cell);
            if v > p.lo && v < p.hi && fresh {
                z.push(zi);
            }
        }
    }
    z.sort_by(f64::total_cmp);
    z
}

/// Coarse scans, one parameter after another (each at the best value of the ones
/// before), from `z`: the best point first, then up to `extra_starts` other local
/// minima of the first scanned parameter's profile.
fn scan(
    params: &[Param],
    mut z: Vec<f64>,
    budget: Budget,
    eval: &mut dyn FnMut(&[f64]) -> Vec<f64>,
) -> Vec<Point> {
    let r = eval(&z);
    let mut cost = sum_sq(&r);
    let mut best_r = r;
    let mut others: Vec<Point> = Vec::new();
    let mut first = true;
    for (i, p) in params.iter().enumerate() {
        if p.scan < 2 {
            continue;
        }
        let profile: Vec<Point> = scan_points(p, budget.grid, z[i])
            .into_iter()
            .map(|zi| {
                let mut zz = z.clone();
                zz[i] = zi;
                // The current point is already evaluated.
                if zz == z {
                    return (cost, zz, best_r.clone());
                }
                let rr = eval(&zz);
                (sum_sq(&rr), zz, rr)
            })
            .collect();
        let Some(k) = (0..profile.len()).min_by(|&a, &b| profile[a].0.total_cmp(&profile[b].0))
        else {
            continue;
        };
        if first {
            first = false;
            let mut minima: Vec<&Point> = (0..profile.len())
                .filter(|&j| j != k)
                .filter(|&j| {
                    let c = profile[j].0;
                    (j == 0 || profile[j - 1].0 > c) && profile.get(j + 1).is_none_or(|q| q.0 > c)
                })
                .map(|j| &profile[j])
                .collect();
            minima.sort_by(|a, b| a.0.total_cmp(&b.0));
            others = minima
                .into_iter()
                .take(budget.extra_starts)
                .cloned()
                .collect();
        }
        if profile[k].0 < cost {
            cost = profile[k].0;
            z = profile[k].1.clone();
            best_r = profile[k].2.clone();
        }
        // The grid is coarse (a cable's stiffness a factor 3 apart) and the cost
        // rough at small scale (quantised replays), where a descent from the grid
        // point can stall or follow a ripple: successive parabolic interpolation
        // along the profile (the parabolic steps of Brent's line search, Brent,
        // *Algorithms for Minimization without Derivatives*, 1973, ch. 5) starts it
        // nearer the valley's floor.
        if budget.parabolic && profile[k].1 == z {
            let mut line: Vec<(f64, f64, Vec<f64>)> = profile
                .iter()
                .map(|(c, zz, r)| (zz[i], *c, r.clone()))
                .collect();
            for _ in 0..PARABOLIC_STEPS {
                let Some(zi) = parabolic_vertex(&line) else {
                    break;
                };
                let mut zz = z.clone();
                zz[i] = zi;
                let rr = eval(&zz);
                let cc = sum_sq(&rr);
                if cc < cost {
                    cost = cc;
                    z = zz;
                    best_r = rr.clone();
                }
                let at = line.partition_point(|p| p.0 < zi);
                line.insert(at, (zi, cc, rr));
            }
        }
    }
    let mut out = vec![(cost, z, best_r)];
    out.extend(others);
    out
}

/// Levenberg-Marquardt from `z` (residuals `r`, cost `cost`) inside the unit box.
fn descend(
    mut z: Vec<f64>,
    mut r: Vec<f64>,
    mut cost: f64,
    max_iterations: usize,
    eval: &mut dyn FnMut(&[f64]) -> Vec<f64>,
) -> (f64, Vec<f64>) {
    let n = z.len();
    let mut lambda = 1e-2;
    // A secant over a hundredth of the range, not a tangent: a closed loop replayed
    // through quantising encoders is a rough function of its parameters at small
    // scale (a tiny change flips a count somewhere), and a tangent there sees
    // only the roughness, so the steps shrink to nothing.
    let h = FD_STEP;
    for _ in 0..max_iterations {
        if !cost.is_finite() {
            break;
        }
        let m = r.len();
        let mut jac = DMatrix::<f64>::zeros(m, n);
        for i in 0..n {
            let mut zz = z.clone();
            // Step inward at the upper bound so the difference stays in the box.
            let step = if z[i] + h > 1.0 { -h } else { h };
            zz[i] += step;
            let rr = eval(&zz);
            for k in 0..m.min(rr.len()) {
                jac[(k, i)] = (rr[k] - r[k]) / step;
            }
        }
        let rv = DVector::from_column_slice(&r);
        let jtj = jac.transpose() * &jac;
        let jtr = jac.transpose() * rv;
        let mut improved = false;
        for _ in 0..6 {
            let mut a = jtj.clone();
            for i in 0..n {
                a[(i, i)] += lambda * (jtj[(i, i)] + 1e-12);
            }
            let Some(delta) = a.lu().solve(&(-&jtr)) else {
                lambda *= 10.0;
                continue;
            };
            let zn: Vec<f64> = (0..n).map(|i| (z[i] + delta[i]).clamp(0.0, 1.0)).collect();
            let moved = (0..n).any(|i| (zn[i] - z[i]).abs() > 1e-9);
            if !moved {
                break;
            }
            let rn = eval(&zn);
            let cn = sum_sq(&rn);
            if cn < cost {
                let rel = (cost - cn) / cost.max(1e-300);
                z = zn;
                r = rn;
                cost = cn;
                lambda = (lambda * 0.3).max(1e-7);
                // Iterating on for a smaller gain moves the parameters by less than
                // their own uncertainty ("a change of 1e-3 fractionally",
                // Press et al., *Numerical Recipes*, 3rd ed., sec. 15.5.2).
                improved = rel > 1e-3;
                break;
            }
            lambda *= 8.0;
        }
        if !improved {
            break;
        }
    }
    (cost, z)
}

/// The minimiser of `nu' A nu / 2 + b' nu` (the normal equations `A nu = -b` of a
/// least-squares fit) inside the box `|nu_i| <= 1`, by projected coordinate
/// descent: Gauss-Seidel sweeps with each step clamped to the box (Bertsekas,
/// *Nonlinear Programming*, 2nd ed., sec. 2.3), a fixed 200 of them. A
/// coordinate with no curvature stays at 0.
pub fn in_unit_box(a: &DMatrix<f64>, b: &DVector<f64>) -> DVector<f64> {
    let g = b.len();
    let mut nu = DVector::<f64>::zeros(g);
    for _ in 0..200 {
        for i in 0..g {
            if a[(i, i)] <= 0.0 {
                continue;
            }
            let rest: f64 = (0..g).filter(|&j| j != i).map(|j| a[(i, j)] * nu[j]).sum();
            nu[i] = (-(b[i] + rest) / a[(i, i)]).clamp(-1.0, 1.0);
        }
    }
    nu
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(name: &'static str, lo: f64, hi: f64, scale: Scale) -> Param {
        Param {
            name,
            lo,
            hi,
            init: 0.5 * (lo + hi),
            neutral: lo,
            typical: 1.0,
            scale,
            scan: 5,
            meaning: "",
        }
    }

    #[test]
    fn recovers_a_nonlinear_model_inside_bounds() {
        // y = a exp(-t / tau), a in [0, 5], tau in [0.01, 10] (log).
        let ts: Vec<f64> = (0..50).map(|k| k as f64 * 0.1).collect();
        let ys: Vec<f64> = ts.iter().map(|t| 2.5 * (-t / 0.7f64).exp()).collect();
        let params = [
            p("a", 0.0, 5.0, Scale::Linear),
            p("tau", 0.01, 10.0, Scale::Log),
        ];
        let res = |v: &[f64]| -> Vec<f64> {
            ts.iter()
                .zip(&ys)
                .map(|(t, y)| v[0] * (-t / v[1]).exp() - y)
                .collect()
        };
        let f = fit(
            &params,
            &[1.0, 1.0],
            Budget {
                max_iterations: 40,
                scan: true,
                ..Budget::default()
            },
            &res,
        );
        assert!((f.values[0] - 2.5).abs() < 1e-4, "{:?}", f);
        assert!((f.values[1] - 0.7).abs() < 1e-4, "{:?}", f);
    }

    #[test]
    fn stops_at_a_bound() {
        let params = [p("a", 0.0, 1.0, Scale::Linear)];
        let res = |v: &[f64]| vec![v[0] - 3.0];
        let f = fit(&params, &[0.2], Budget::default(), &res);
        assert!((f.values[0] - 1.0).abs() < 1e-9, "{:?}", f);
    }

    #[test]
    fn the_box_fit_is_the_solve_inside_and_the_constrained_optimum_outside() {
        use nalgebra::{DMatrix, DVector};
        // Inside the box: the normal equations' solution.
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.5, 0.5, 1.0]);
        let b = DVector::from_vec(vec![-0.5, 0.2]);
        let exact = -(a.clone().try_inverse().unwrap() * &b);
        let nu = super::in_unit_box(&a, &b);
        assert!((nu - exact).norm() < 1e-9);
        // The unconstrained optimum (2.63, -1.01) is outside: the first coordinate sits
        // on its bound and the second minimises given it (KKT: the gradient
        // pushes out of the box on the bound, vanishes on the free coordinate).
        let b = DVector::from_vec(vec![-4.75, -0.3]);
        let nu = super::in_unit_box(&a, &b);
        let grad = &a * &nu + &b;
        assert!((nu[0] - 1.0).abs() < 1e-12 && grad[0] < 0.0, "{nu} {grad}");
        assert!(nu[1].abs() < 1.0 && grad[1].abs() < 1e-9, "{nu} {grad}");
    }
}
