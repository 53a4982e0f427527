//! Obstacles the controller knows only through measurements: each sample a
//! sensor measures every obstacle's centre with Gaussian noise, the
//! measurement reaches the controller a whole number of samples late, and
//! the controller's belief (position and velocity) is a least-squares line
//! through the last few measurements it has, extrapolated over the horizon.
//!
//! ```
//! use nalgebra::Vector3;
//! use robot_arm::{Obstacle, ObstacleSensing, ObstacleSensor};
//!
//! // A sphere descending at 12 mm/s, measured without noise, one sample late.
//! let truth = vec![Obstacle::moving(Vector3::new(0.6, 0.0, 0.9), 0.05, Vector3::new(0.0, 0.0, -0.012))?];
//! let sensing = ObstacleSensing { position_noise: 0.0, delay_samples: 1, velocity_window: 4, seed: 1 };
//! let mut sensor = ObstacleSensor::new(sensing, &truth, 0.5)?;
//! for k in 0..10 {
//!     sensor.measure(k as f64 * 0.5);
//! }
//! let belief = sensor.belief();
//! // Noise-free measurements of a straight motion give it back exactly.
//! assert!((belief[0].velocity - truth[0].velocity).norm() < 1e-12);
//! assert!((belief[0].center_at(4.5) - truth[0].center_at(4.5)).norm() < 1e-12);
//! # Ok::<(), robot_arm::Error>(())
//! ```

use std::collections::VecDeque;

use nalgebra::Vector3;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_distr::{Distribution, Normal};

use crate::error::{Error, invalid};
use crate::geometry::Obstacle;

/// The longest delay a scenario may give, samples.
pub const MAX_DELAY_SAMPLES: usize = 100;
/// The most measurements a velocity may be fitted over.
pub const MAX_VELOCITY_WINDOW: usize = 100;

/// How the controller measures the obstacles (a scenario's
/// `[obstacle_sensing]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObstacleSensing {
    /// The standard deviation of each coordinate of a measured centre, m.
    pub position_noise: f64,
    /// Whole samples between a measurement and the step that first sees it.
    pub delay_samples: usize,
    /// The measurements (at most) the position and velocity are fitted
    /// over; 1 takes the last measurement as a fixed obstacle.
    pub velocity_window: usize,
    /// The seed of the measurement noise.
    pub seed: u64,
}

impl ObstacleSensing {
    /// Checks the fields, naming the one that is wrong.
    ///
    /// # Errors
    /// [`Error::Invalid`] for a negative or non-finite noise, a delay above
    /// [`MAX_DELAY_SAMPLES`], or a window of 0 or above
    /// [`MAX_VELOCITY_WINDOW`].
    pub fn validate(&self) -> Result<(), Error> {
        if !(self.position_noise.is_finite() && self.position_noise >= 0.0) {
            return Err(invalid(
                "obstacle_sensing.position_noise",
                self.position_noise,
                "must be non-negative and finite (m)",
            ));
        }
        if self.delay_samples > MAX_DELAY_SAMPLES {
            return Err(invalid(
                "obstacle_sensing.delay_samples",
                self.delay_samples,
                format!("at most {MAX_DELAY_SAMPLES} samples"),
            ));
        }
        if self.velocity_window == 0 || self.velocity_window > MAX_VELOCITY_WINDOW {
            return Err(invalid(
                "obstacle_sensing.velocity_window",
                self.velocity_window,
                format!("between 1 and {MAX_VELOCITY_WINDOW} measurements"),
            ));
        }
        Ok(())
    }
}

/// The sensor and the controller's belief about the obstacles.
#[derive(Clone, Debug)]
pub struct ObstacleSensor {
    sensing: ObstacleSensing,
    truth: Vec<Obstacle>,
    sample_time: f64,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    /// Measurements taken and not yet delivered: time and centres.
    in_flight: VecDeque<(f64, Vec<Vector3<f64>>)>,
    /// The last `velocity_window` delivered measurements.
    delivered: VecDeque<(f64, Vec<Vector3<f64>>)>,
    belief: Vec<Obstacle>,
}

impl ObstacleSensor {
    /// A sensor of the obstacles `truth` (where they really are), sampled
    /// every `sample_time` seconds. Before its first measurement, the
    /// belief is the obstacles where they are at `t = 0`, at rest.
    ///
    /// # Errors
    /// As [`ObstacleSensing::validate`], and [`Error::Invalid`] for a
    /// sample time that is not positive and finite.
    pub fn new(
        sensing: ObstacleSensing,
        truth: &[Obstacle],
        sample_time: f64,
    ) -> Result<Self, Error> {
        sensing.validate()?;
        if !(sample_time.is_finite() && sample_time > 0.0) {
            return Err(invalid(
                "sample_time",
                sample_time,
                "must be positive and finite",
            ));
        }
        let noise = Normal::new(0.0, sensing.position_noise).map_err(|e| {
            invalid(
                "obstacle_sensing.position_noise",
                sensing.position_noise,
                e.to_string(),
            )
        })?;
        let belief = truth
            .iter()
            .map(|o| Obstacle {
                velocity: Vector3::zeros(),
                ..*o
            })
            .collect();
        Ok(Self {
            sensing,
            truth: truth.to_vec(),
            sample_time,
            rng: ChaCha8Rng::seed_from_u64(sensing.seed),
            noise,
            in_flight: VecDeque::with_capacity(sensing.delay_samples + 1),
            delivered: VecDeque::with_capacity(sensing.velocity_window),
            belief,
        })
    }

    /// Measures every obstacle at time `t` (once per sample, in order) and
    /// updates the belief from the measurements delivered by then: those
    /// taken `delay_samples` samples ago and earlier.
    pub fn measure(&mut self, t: f64) {
        let centres = self
            .truth
            .iter()
            .map(|o| {
                let c = o.center_at(t);
                let rng = &mut self.rng;
                let noise = &self.noise;
                c + Vector3::from_fn(|_, _| noise.sample(rng))
            })
            .collect();
        self.in_flight.push_back((t, centres));
        let due = t - self.sensing.delay_samples as f64 * self.sample_time;
        // Half a sample of slack: sample times are sums of rounded steps.
        while self
            .in_flight
            .front()
            .is_some_and(|(taken, _)| *taken <= due + 0.5 * self.sample_time)
        {
            let m = self.in_flight.pop_front().expect("front checked");
            if self.delivered.len() == self.sensing.velocity_window {
                self.delivered.pop_front();
            }
            self.delivered.push_back(m);
        }
        self.fit();
    }

    /// Where the controller believes the obstacles are: a constant-velocity
    /// motion through the delivered measurements (the true radii).
    pub fn belief(&self) -> &[Obstacle] {
        &self.belief
    }

    /// The least-squares line `c(t) = a + v (t - t_mean)` through the
    /// delivered measurements of each obstacle, as an [`Obstacle`] whose
    /// centre at `t = 0` is `a - v t_mean`.
    fn fit(&mut self) {
        let n = self.delivered.len();
        if n == 0 {
            return;
        }
        let t_mean = self.delivered.iter().map(|(t, _)| t).sum::<f64>() / n as f64;
        let s_tt: f64 = self
            .delivered
            .iter()
            .map(|(t, _)| (t - t_mean) * (t - t_mean))
            .sum();
        for (i, belief) in self.belief.iter_mut().enumerate() {
            let mean = self
                .delivered
                .iter()
                .map(|(_, c)| c[i])
                .sum::<Vector3<f64>>()
                / n as f64;
            let velocity = if n >= 2 && s_tt > 0.0 {
                self.delivered
                    .iter()
                    .map(|(t, c)| (c[i] - mean) * (t - t_mean))
                    .sum::<Vector3<f64>>()
                    / s_tt
            } else {
                Vector3::zeros()
            };
            belief.velocity = velocity;
            belief.center = mean - velocity * t_mean;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sensing(noise: f64, delay: usize, window: usize) -> ObstacleSensing {
        ObstacleSensing {
            position_noise: noise,
            delay_samples: delay,
            velocity_window: window,
            seed: 7,
        }
    }

    fn descending() -> Vec<Obstacle> {
        vec![
            Obstacle::moving(
                Vector3::new(0.6, 0.0, 0.95),
                0.05,
                Vector3::new(0.0, 0.0, -0.012),
            )
            .unwrap(),
        ]
    }

    #[test]
    fn a_delay_shows_the_obstacle_where_it_was() {
        // Window 1: the belief is the last delivered measurement, at rest.
        let truth = descending();
        let mut s = ObstacleSensor::new(sensing(0.0, 3, 1), &truth, 0.5).unwrap();
        for k in 0..=10 {
            s.measure(k as f64 * 0.5);
        }
        let seen = s.belief()[0].center_at(123.0);
        let expected = truth[0].center_at(7.0 * 0.5);
        assert!(
            (seen - expected).norm() < 1e-12,
            "{seen} against {expected}"
        );
        assert_eq!(s.belief()[0].velocity, Vector3::zeros());
        assert_eq!(s.belief()[0].radius, 0.05);
    }

    #[test]
    fn before_the_first_delivery_the_obstacle_is_where_it_started() {
        let truth = descending();
        let mut s = ObstacleSensor::new(sensing(0.0, 2, 4), &truth, 0.5).unwrap();
        s.measure(0.0);
        s.measure(0.5);
        assert_eq!(s.belief()[0].center, truth[0].center);
        assert_eq!(s.belief()[0].velocity, Vector3::zeros());
        s.measure(1.0);
        // One measurement delivered (t = 0): a position, no velocity yet.
        assert!((s.belief()[0].center - truth[0].center).norm() < 1e-12);
    }

    #[test]
    fn noisy_velocities_scatter_as_least_squares_says() {
        // The slope of a least-squares line through n points spaced h apart
        // with independent noise sigma has the standard deviation
        // sigma / (h sqrt(n (n^2 - 1) / 12)).
        let (sigma, h, n) = (0.004, 0.5, 6usize);
        let predicted = sigma / (h * ((n * (n * n - 1)) as f64 / 12.0).sqrt());
        let truth = descending();
        let mut sq = 0.0;
        let runs = 400;
        for seed in 0..runs {
            let mut sense = sensing(sigma, 0, n);
            sense.seed = seed;
            let mut s = ObstacleSensor::new(sense, &truth, h).unwrap();
            for k in 0..n {
                s.measure(k as f64 * h);
            }
            let e = s.belief()[0].velocity - truth[0].velocity;
            sq += e.norm_squared() / 3.0;
        }
        let measured = (sq / runs as f64).sqrt();
        assert!(
            (measured / predicted - 1.0).abs() < 0.1,
            "{measured} against {predicted}"
        );
    }

    #[test]
    fn bad_settings_are_named() {
        let truth = descending();
        for (s, field) in [
            (sensing(-1.0, 0, 2), "position_noise"),
            (sensing(f64::NAN, 0, 2), "position_noise"),
            (sensing(0.0, MAX_DELAY_SAMPLES + 1, 2), "delay_samples"),
            (sensing(0.0, 0, 0), "velocity_window"),
            (sensing(0.0, 0, MAX_VELOCITY_WINDOW + 1), "velocity_window"),
        ] {
            let err = ObstacleSensor::new(s, &truth, 0.5).unwrap_err().to_string();
            assert!(err.contains(field), "{err}");
        }
        let err = ObstacleSensor::new(sensing(0.0, 0, 2), &truth, 0.0)
            .unwrap_err()
            .to_string();
        assert!(err.contains("sample_time"), "{err}");
    }
}
