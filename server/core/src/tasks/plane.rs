//! The plane a task's path lies in: the principal axes of its positions.
//! The writing task's figure eight lies in the y–z plane, so drawing it in
//! x–y or x–z shows a line; drawn in its own plane it shows its shape.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// Principal axes of a path: `u` the longest extent, `v` the second,
/// `normal = u × v` the one the path barely moves along (snapped to the
/// coordinate axes when the plane is within 5° of a coordinate plane).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskPlane {
    /// Mean position (m).
    pub origin: Vector3<f64>,
    pub u: Vector3<f64>,
    pub v: Vector3<f64>,
    pub normal: Vector3<f64>,
    /// Standard deviation of the path along u, v and the normal (m).
    pub spread: [f64; 3],
}

/// Flips `a` so that its largest component is positive: the same path
/// always gives the same axes.
fn canonical(a: Vector3<f64>) -> Vector3<f64> {
    let k = a.iamax();
    if a[k] < 0.0 { -a } else { a }
}

impl TaskPlane {
    /// The principal axes of `points`; `None` for fewer than two points.
    /// For a straight path `v` is the axis perpendicular to `u` closest to
    /// vertical (z), so a line still gets a readable plane.
    pub fn of(points: &[Vector3<f64>]) -> Option<TaskPlane> {
        if points.len() < 2 {
            return None;
        }
        let n = points.len() as f64;
        let origin = points.iter().sum::<Vector3<f64>>() / n;
        let cov = points
            .iter()
            .map(|p| (p - origin) * (p - origin).transpose())
            .sum::<Matrix3<f64>>()
            / n;
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let axis = |i: usize| eig.eigenvectors.column(order[i]).into_owned();
        let spread = order.map(|i| eig.eigenvalues[i].max(0.0).sqrt());
        let u = canonical(axis(0));
        let mut v = canonical(axis(1));
        if spread[1] <= 1e-6 * spread[0].max(1e-12) {
            let z = Vector3::z();
            let along = z - u * u.dot(&z);
            v = if along.norm() > 1e-6 {
                along.normalize()
            } else {
                canonical(u.cross(&Vector3::x()).normalize())
            };
        }
        let mut plane = TaskPlane {
            origin,
            u,
            v,
            normal: u.cross(&v),
            spread,
        };
        // A plane within 5° of a coordinate plane is drawn in that plane's
        // own axes (larger spread first): labels an operator reads at once.
        let k = plane.normal.iamax();
        if plane.normal[k].abs() >= 5f64.to_radians().cos() {
            let others: Vec<usize> = (0..3).filter(|&i| i != k).collect();
            let sd = |i: usize| {
                let e = Vector3::ith(i, 1.0);
                (points.iter().map(|p| (p - origin).dot(&e).powi(2)).sum::<f64>() / n).sqrt()
            };
            let (a, b) = if sd(others[0]) >= sd(others[1]) {
                (others[0], others[1])
            } else {
                (others[1], others[0])
            };
            plane.u = Vector3::ith(a, 1.0);
            plane.v = Vector3::ith(b, 1.0);
            plane.normal = plane.u.cross(&plane.v);
            plane.spread = [sd(a), sd(b), sd(k)];
        }
        Some(plane)
    }

    /// `p` in plane coordinates: (along u, along v, out of the plane), m.
    pub fn project(&self, p: &Vector3<f64>) -> [f64; 3] {
        let d = p - self.origin;
        [d.dot(&self.u), d.dot(&self.v), d.dot(&self.normal)]
    }
}

/// A readable name for a unit axis: `+y` when it is within 5° of one, else its components.
pub fn axis_name(a: &Vector3<f64>) -> String {
    let k = a.iamax();
    if a[k].abs() >= 5f64.to_radians().cos() {
        format!("{}{}", if a[k] < 0.0 { "−" } else { "+" }, ["x", "y", "z"][k])
    } else {
        format!("({:.2}, {:.2}, {:.2})", a.x, a.y, a.z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_figure_eight_in_the_y_z_plane_gets_that_plane() {
        let pts: Vec<Vector3<f64>> = (0..400)
            .map(|i| {
                let t = i as f64 / 400.0 * std::f64::consts::TAU;
                Vector3::new(0.45, -0.22 + 0.15 * t.sin(), 1.3 + 0.075 * (2.0 * t).sin())
            })
            .collect();
        let p = TaskPlane::of(&pts).unwrap();
        assert!((p.u - Vector3::y()).norm() < 1e-9, "{p:?}");
        assert!((p.v - Vector3::z()).norm() < 1e-9, "{p:?}");
        assert!(p.spread[2] < 1e-12);
        assert_eq!(axis_name(&p.u), "+y");
        assert!(p.project(&Vector3::new(0.45, -0.07, 1.3))[0] > 0.149);
    }

    #[test]
    fn a_straight_path_gets_the_vertical_plane_through_it() {
        let pts: Vec<Vector3<f64>> = (0..10)
            .map(|i| Vector3::new(0.35 + 0.04 * i as f64, -0.24, 1.1))
            .collect();
        let p = TaskPlane::of(&pts).unwrap();
        assert!((p.u - Vector3::x()).norm() < 1e-9);
        assert!((p.v - Vector3::z()).norm() < 1e-9);
        assert!(TaskPlane::of(&pts[..1]).is_none());
    }
}
