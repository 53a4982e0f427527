//! Reference paths with their time law: traversed once at constant speed from
//! their first point at `t = 0`, staying at their end afterwards
//! (robot-arm/docs/model.md#path).

use nalgebra::Vector3;

use crate::error::{Error, invalid};

/// A polyline, open or closed, traversed at constant speed.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    points: Vec<Vector3<f64>>,
    closed: bool,
    speed: f64,
    /// Arc length at each vertex of the traversal (the closing vertex included
    /// when closed).
    cumulative: Vec<f64>,
}

impl Polyline {
    /// A polyline through `points` (m) at `speed` (m/s); a closed one returns
    /// to its first point.
    ///
    /// # Errors
    /// [`Error::Invalid`] with fewer than two points, a non-finite coordinate,
    /// a zero total length, or a speed that is not positive and finite.
    pub fn new(points: Vec<Vector3<f64>>, closed: bool, speed: f64) -> Result<Self, Error> {
        if points.len() < 2 {
            return Err(invalid(
                "points",
                points.len(),
                "a polyline needs at least two points",
            ));
        }
        for (i, p) in points.iter().enumerate() {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(invalid(
                    format!("points[{i}]"),
                    format!("{:?}", p.as_slice()),
                    "must be finite",
                ));
            }
        }
        check_speed(speed)?;
        let mut cumulative = vec![0.0];
        let n = points.len();
        let vertices = if closed { n + 1 } else { n };
        for i in 1..vertices {
            let step = (points[i % n] - points[i - 1]).norm();
            cumulative.push(cumulative[i - 1] + step);
        }
        if *cumulative.last().unwrap_or(&0.0) <= 0.0 {
            return Err(invalid("points", "all equal", "the path has zero length"));
        }
        Ok(Self {
            points,
            closed,
            speed,
            cumulative,
        })
    }

    /// The vertices, as given (without the closing repetition).
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// Whether the path returns to its first point.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    fn length(&self) -> f64 {
        *self.cumulative.last().unwrap_or(&0.0)
    }

    fn at_arc_length(&self, s: f64) -> Vector3<f64> {
        let s = s.clamp(0.0, self.length());
        let n = self.points.len();
        // The first vertex whose arc length is >= s, minus one: the segment.
        let seg = self
            .cumulative
            .partition_point(|&c| c < s)
            .saturating_sub(1);
        let seg = seg.min(self.cumulative.len() - 2);
        let (a, b) = (self.points[seg], self.points[(seg + 1) % n]);
        let span = self.cumulative[seg + 1] - self.cumulative[seg];
        if span <= 0.0 {
            return a;
        }
        a + (b - a) * ((s - self.cumulative[seg]) / span)
    }
}

/// A full circle traversed once at constant speed, counter-clockwise about its
/// normal (right-hand rule).
///
/// The angle is measured in the circle's plane from the direction `u`: world
/// x projected onto the plane, or world y when the normal is parallel to x;
/// `v = n x u` is the direction at +90 degrees. For a horizontal circle
/// (normal z) angle 0 points along x and 90 degrees along y; for a circle in a
/// plane `x = const` (normal x), 0 points along y and 90 degrees along z.
#[derive(Clone, Debug, PartialEq)]
pub struct Circle {
    centre: Vector3<f64>,
    radius: f64,
    normal: Vector3<f64>,
    start_angle: f64,
    speed: f64,
    u: Vector3<f64>,
    v: Vector3<f64>,
}

impl Circle {
    /// A circle of `radius` (m) about `centre` in the plane with `normal`,
    /// starting at `start_angle` (rad), traversed at `speed` (m/s).
    ///
    /// # Errors
    /// [`Error::Invalid`] for a radius or speed that is not positive and
    /// finite, a zero or non-finite normal, or a non-finite centre or angle.
    pub fn new(
        centre: Vector3<f64>,
        radius: f64,
        normal: Vector3<f64>,
        start_angle: f64,
        speed: f64,
    ) -> Result<Self, Error> {
        if !centre.iter().all(|v| v.is_finite()) {
            return Err(invalid(
                "centre",
                format!("{:?}", centre.as_slice()),
                "must be finite",
            ));
        }
        if !(radius.is_finite() && radius > 0.0) {
            return Err(invalid("radius", radius, "must be positive and finite"));
        }
        let norm = normal.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(invalid(
                "normal",
                format!("{:?}", normal.as_slice()),
                "must be a non-zero finite vector",
            ));
        }
        if !start_angle.is_finite() {
            return Err(invalid("start_angle", start_angle, "must be finite"));
        }
        check_speed(speed)?;
        let n = normal / norm;
        let project = |axis: Vector3<f64>| axis - n * n.dot(&axis);
        let mut u = project(Vector3::x());
        if u.norm() < 1e-9 {
            u = project(Vector3::y());
        }
        let u = u.normalize();
        let v = n.cross(&u);
        Ok(Self {
            centre,
            radius,
            normal: n,
            start_angle,
            speed,
            u,
            v,
        })
    }

    /// The centre, m.
    pub fn centre(&self) -> Vector3<f64> {
        self.centre
    }

    /// The radius, m.
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The unit normal.
    pub fn normal(&self) -> Vector3<f64> {
        self.normal
    }

    /// The point at angle `angle` (rad) from the reference direction.
    pub fn point_at_angle(&self, angle: f64) -> Vector3<f64> {
        self.centre + (self.u * angle.cos() + self.v * angle.sin()) * self.radius
    }

    /// The smallest and largest distance of the circle's points from `p`, m
    /// (exact).
    pub fn distance_range_from(&self, p: &Vector3<f64>) -> (f64, f64) {
        let w = self.centre - p;
        let along = w.dot(&self.normal);
        let in_plane = (w - self.normal * along).norm();
        let near = (in_plane - self.radius).abs();
        let far = in_plane + self.radius;
        (near.hypot(along), far.hypot(along))
    }
}

fn check_speed(speed: f64) -> Result<(), Error> {
    if speed.is_finite() && speed > 0.0 {
        Ok(())
    } else {
        Err(invalid("speed", speed, "must be positive and finite"))
    }
}

/// A reference path with its time law.
#[derive(Clone, Debug, PartialEq)]
pub enum Path {
    /// A polyline (the paper's rectangle is a closed one).
    Polyline(Polyline),
    /// A circle.
    Circle(Circle),
}

impl Path {
    /// The traversal speed, m/s.
    pub fn speed(&self) -> f64 {
        match self {
            Path::Polyline(p) => p.speed,
            Path::Circle(c) => c.speed,
        }
    }

    /// The length of one traversal, m.
    pub fn length(&self) -> f64 {
        match self {
            Path::Polyline(p) => p.length(),
            Path::Circle(c) => 2.0 * std::f64::consts::PI * c.radius,
        }
    }

    /// The time one traversal takes, s.
    pub fn duration(&self) -> f64 {
        self.length() / self.speed()
    }

    /// The reference point at time `t` (s): the start before `t = 0`, the end
    /// after [`Path::duration`].
    pub fn reference(&self, t: f64) -> Vector3<f64> {
        let s = (self.speed() * t).clamp(0.0, self.length());
        match self {
            Path::Polyline(p) => p.at_arc_length(s),
            Path::Circle(c) => c.point_at_angle(c.start_angle + s / c.radius),
        }
    }

    /// The first point (the reference at `t = 0`).
    pub fn start(&self) -> Vector3<f64> {
        self.reference(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn rectangle() -> Path {
        let pts = vec![
            Vector3::new(0.6, -0.3, 0.2),
            Vector3::new(0.6, 0.3, 0.2),
            Vector3::new(0.6, 0.3, 0.6),
            Vector3::new(0.6, -0.3, 0.6),
        ];
        Path::Polyline(Polyline::new(pts, true, 0.04).unwrap())
    }

    #[test]
    fn rectangle_reference_at_known_times() {
        // The rectangle of robot-arm/docs/model.md#scenarios: perimeter 2 m
        // at 0.04 m/s, 50 s.
        let path = rectangle();
        assert_relative_eq!(path.length(), 2.0, epsilon = 1e-12);
        assert_relative_eq!(path.duration(), 50.0, epsilon = 1e-10);
        let cases = [
            (-1.0, [0.6, -0.3, 0.2]),
            (0.0, [0.6, -0.3, 0.2]),
            (7.5, [0.6, 0.0, 0.2]),   // 0.3 m along the bottom edge
            (15.0, [0.6, 0.3, 0.2]),  // second corner
            (20.0, [0.6, 0.3, 0.4]),  // half way up
            (30.0, [0.6, 0.1, 0.6]),  // 0.2 m along the top edge
            (45.0, [0.6, -0.3, 0.4]), // half way down the closing edge
            (50.0, [0.6, -0.3, 0.2]),
            (55.0, [0.6, -0.3, 0.2]),
        ];
        for (t, want) in cases {
            assert_relative_eq!(path.reference(t), Vector3::from(want), epsilon = 1e-12);
        }
    }

    #[test]
    fn open_polyline_stays_at_its_end() {
        let path = Path::Polyline(
            Polyline::new(
                vec![Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.3, 0.4, 0.0)],
                false,
                0.1,
            )
            .unwrap(),
        );
        assert_relative_eq!(path.length(), 0.5);
        assert_relative_eq!(
            path.reference(2.5),
            Vector3::new(0.15, 0.2, 0.0),
            epsilon = 1e-15
        );
        assert_relative_eq!(path.reference(100.0), Vector3::new(0.3, 0.4, 0.0));
    }

    #[test]
    fn circle_reference_at_known_times() {
        let r = 0.2;
        let speed = 0.05;
        let quarter = std::f64::consts::FRAC_PI_2 * r / speed;
        // Normal x: angle 0 along +y, 90 degrees along +z.
        let c = Path::Circle(
            Circle::new(Vector3::new(0.6, 0.0, 0.4), r, Vector3::x(), 0.0, speed).unwrap(),
        );
        assert_relative_eq!(c.length(), 2.0 * std::f64::consts::PI * r);
        assert_relative_eq!(
            c.reference(0.0),
            Vector3::new(0.6, 0.2, 0.4),
            epsilon = 1e-15
        );
        assert_relative_eq!(
            c.reference(quarter),
            Vector3::new(0.6, 0.0, 0.6),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            c.reference(2.0 * quarter),
            Vector3::new(0.6, -0.2, 0.4),
            epsilon = 1e-12
        );
        assert_relative_eq!(
            c.reference(1e3),
            Vector3::new(0.6, 0.2, 0.4),
            epsilon = 1e-12
        );
        // Normal z, starting at 90 degrees: along +y first, then -x.
        let c = Path::Circle(
            Circle::new(
                Vector3::zeros(),
                r,
                Vector3::z() * 3.0,
                std::f64::consts::FRAC_PI_2,
                speed,
            )
            .unwrap(),
        );
        assert_relative_eq!(c.start(), Vector3::new(0.0, 0.2, 0.0), epsilon = 1e-15);
        assert_relative_eq!(
            c.reference(quarter),
            Vector3::new(-0.2, 0.0, 0.0),
            epsilon = 1e-12
        );
    }

    #[test]
    fn circle_distance_range_is_exact() {
        let c = Circle::new(
            Vector3::new(0.5, 0.1, 0.3),
            0.2,
            Vector3::new(1.0, 1.0, 0.0),
            0.3,
            0.1,
        )
        .unwrap();
        let p = Vector3::new(0.1, -0.2, 0.05);
        let (near, far) = c.distance_range_from(&p);
        let n = 100_000;
        let (mut lo, mut hi) = (f64::INFINITY, 0f64);
        for i in 0..n {
            let d = (c.point_at_angle(i as f64 / n as f64 * std::f64::consts::TAU) - p).norm();
            lo = lo.min(d);
            hi = hi.max(d);
        }
        assert!(
            (near - lo).abs() < 1e-8 && (far - hi).abs() < 1e-8,
            "{near} {lo} {far} {hi}"
        );
    }

    #[test]
    fn invalid_paths_are_refused() {
        assert!(Polyline::new(vec![Vector3::zeros()], false, 0.1).is_err());
        assert!(Polyline::new(vec![Vector3::zeros(), Vector3::zeros()], false, 0.1).is_err());
        assert!(Polyline::new(vec![Vector3::zeros(), Vector3::x()], false, 0.0).is_err());
        assert!(Circle::new(Vector3::zeros(), -1.0, Vector3::z(), 0.0, 0.1).is_err());
        assert!(Circle::new(Vector3::zeros(), 1.0, Vector3::zeros(), 0.0, 0.1).is_err());
    }
}
