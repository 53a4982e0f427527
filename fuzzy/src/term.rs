//! Membership functions and linguistic terms.

use crate::error::{Error, Result};
use crate::expr::Expression;
use crate::limits::MAX_POINTS;

/// The shape of a membership function, with its parameters.
///
/// Parameter order and formulas follow fuzzylite 6.0 (and thus its FCL and
/// FLL files); MATLAB's order differs for some shapes (see each variant).
/// Build shapes with the validating constructors ([`Shape::triangle`], ...),
/// or build a variant directly and let [`Term::new`] validate it.
///
/// `Constant`, `Linear` and `Function` are Takagi-Sugeno output terms: their
/// "membership" is the crisp value a rule proposes.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum Shape {
    /// 0 at `a`, 1 at `b`, 0 at `c` (`a <= b <= c`, `a < c`). MATLAB `trimf`.
    Triangle {
        /// Left foot.
        a: f64,
        /// Peak.
        b: f64,
        /// Right foot.
        c: f64,
    },
    /// 0 at `a`, 1 on `[b, c]`, 0 at `d` (`a <= b <= c <= d`, `a < d`). MATLAB `trapmf`.
    Trapezoid {
        /// Left foot.
        a: f64,
        /// Left shoulder.
        b: f64,
        /// Right shoulder.
        c: f64,
        /// Right foot.
        d: f64,
    },
    /// `exp(-(x - mean)^2 / (2 sd^2))`. MATLAB `gaussmf [sd mean]`.
    Gaussian {
        /// Centre.
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
    },
    /// Two-sided Gaussian: left half of a Gaussian at `mean_a`, 1 between the
    /// means, right half of a Gaussian at `mean_b`. MATLAB `gauss2mf`;
    /// fuzzylite `GaussianProduct`.
    GaussianProduct {
        /// Left centre.
        mean_a: f64,
        /// Left standard deviation (> 0).
        sd_a: f64,
        /// Right centre.
        mean_b: f64,
        /// Right standard deviation (> 0).
        sd_b: f64,
    },
    /// Generalised bell `1 / (1 + |(x - center) / width|^(2 slope))`. MATLAB `gbellmf [width slope center]`.
    Bell {
        /// Centre.
        center: f64,
        /// Half width at membership 0.5 (> 0).
        width: f64,
        /// Slope exponent (> 0).
        slope: f64,
    },
    /// `1 / (1 + exp(-slope (x - inflection)))`. MATLAB `sigmf [slope inflection]`.
    Sigmoid {
        /// Where membership is 0.5.
        inflection: f64,
        /// Steepness (negative: decreasing).
        slope: f64,
    },
    /// `|s(x; left, rising) - s(x; right, falling)|` with `s` a sigmoid. MATLAB `dsigmf`.
    SigmoidDifference {
        /// Inflection of the rising sigmoid.
        left: f64,
        /// Slope of the rising sigmoid.
        rising: f64,
        /// Slope of the falling sigmoid.
        falling: f64,
        /// Inflection of the falling sigmoid.
        right: f64,
    },
    /// `s(x; left, rising) * s(x; right, falling)` with `s` a sigmoid. MATLAB `psigmf`.
    SigmoidProduct {
        /// Inflection of the first sigmoid.
        left: f64,
        /// Slope of the first sigmoid.
        rising: f64,
        /// Slope of the second sigmoid.
        falling: f64,
        /// Inflection of the second sigmoid.
        right: f64,
    },
    /// Smooth step from 0 at `start` to 1 at `end` (two parabolas). MATLAB `smf`.
    SShape {
        /// Where it leaves 0.
        start: f64,
        /// Where it reaches 1 (> start).
        end: f64,
    },
    /// Smooth step from 1 at `start` to 0 at `end`. MATLAB `zmf`.
    ZShape {
        /// Where it leaves 1.
        start: f64,
        /// Where it reaches 0 (> start).
        end: f64,
    },
    /// An S-shape up from `a` to `b`, 1 on `[b, c]`, a Z-shape down to `d`. MATLAB `pimf`.
    PiShape {
        /// Bottom left.
        a: f64,
        /// Top left.
        b: f64,
        /// Top right.
        c: f64,
        /// Bottom right.
        d: f64,
    },
    /// Linear from 0 at `start` to 1 at `end` (either order), constant outside.
    Ramp {
        /// Where membership is 0.
        start: f64,
        /// Where membership is 1.
        end: f64,
    },
    /// 1 on `[start, end]`, 0 elsewhere.
    Rectangle {
        /// Left edge.
        start: f64,
        /// Right edge.
        end: f64,
    },
    /// `(1 + cos(2 pi (x - center) / width)) / 2` on `center ± width / 2`, 0 outside.
    Cosine {
        /// Centre.
        center: f64,
        /// Support width (> 0).
        width: f64,
    },
    /// fuzzylite's concave shape: `(end - inflection) / (2 end - inflection - x)`
    /// below `end` (increasing when `inflection < end`), 1 beyond.
    Concave {
        /// Where membership is 0.5.
        inflection: f64,
        /// Where membership reaches 1.
        end: f64,
    },
    /// `exp(-|10 (x - center) / width|)`.
    Spike {
        /// Centre.
        center: f64,
        /// Width (> 0).
        width: f64,
    },
    /// Piecewise linear through the points `(x, membership)`, constant
    /// beyond the first and last point (fuzzylite `Discrete`). `x` must not
    /// decrease; two equal `x` in a row make a jump.
    Points(Vec<(f64, f64)>),
    /// Takagi-Sugeno: a constant (a singleton output).
    Constant(f64),
    /// Takagi-Sugeno: `c1 x1 + ... + cn xn + c0` over the system's inputs in
    /// order; with only `n` coefficients, `c0 = 0`.
    Linear(Vec<f64>),
    /// Takagi-Sugeno: an arithmetic expression of the system's variables.
    Function(Expression),
}

fn bad(shape: &'static str, reason: impl Into<String>) -> Error {
    Error::InvalidShape {
        shape,
        reason: reason.into(),
    }
}

impl Shape {
    /// A validated triangle.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] unless `a <= b <= c`, `a < c`, all finite.
    pub fn triangle(a: f64, b: f64, c: f64) -> Result<Shape> {
        Shape::Triangle { a, b, c }.validated()
    }
    /// A validated trapezoid.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] unless `a <= b <= c <= d`, `a < d`, all finite.
    pub fn trapezoid(a: f64, b: f64, c: f64, d: f64) -> Result<Shape> {
        Shape::Trapezoid { a, b, c, d }.validated()
    }
    /// A validated Gaussian.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] unless `sd > 0`, both finite.
    pub fn gaussian(mean: f64, sd: f64) -> Result<Shape> {
        Shape::Gaussian { mean, sd }.validated()
    }
    /// A validated generalised bell.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] unless `width > 0` and `slope > 0`.
    pub fn bell(center: f64, width: f64, slope: f64) -> Result<Shape> {
        Shape::Bell {
            center,
            width,
            slope,
        }
        .validated()
    }
    /// A validated sigmoid.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] unless both parameters are finite.
    pub fn sigmoid(inflection: f64, slope: f64) -> Result<Shape> {
        Shape::Sigmoid { inflection, slope }.validated()
    }
    /// A validated piecewise-linear shape.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] unless there are at least two points, `x`
    /// never decreases (at most two equal in a row), memberships lie in `[0, 1]`.
    pub fn points(points: &[(f64, f64)]) -> Result<Shape> {
        Shape::Points(points.to_vec()).validated()
    }
    /// A validated ramp.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] if `start == end` or a parameter is not finite.
    pub fn ramp(start: f64, end: f64) -> Result<Shape> {
        Shape::Ramp { start, end }.validated()
    }

    fn validated(self) -> Result<Shape> {
        self.validate()?;
        Ok(self)
    }

    /// The fuzzylite class name (`Triangle`, `Discrete`, ...), also used in FCL.
    pub fn name(&self) -> &'static str {
        match self {
            Shape::Triangle { .. } => "Triangle",
            Shape::Trapezoid { .. } => "Trapezoid",
            Shape::Gaussian { .. } => "Gaussian",
            Shape::GaussianProduct { .. } => "GaussianProduct",
            Shape::Bell { .. } => "Bell",
            Shape::Sigmoid { .. } => "Sigmoid",
            Shape::SigmoidDifference { .. } => "SigmoidDifference",
            Shape::SigmoidProduct { .. } => "SigmoidProduct",
            Shape::SShape { .. } => "SShape",
            Shape::ZShape { .. } => "ZShape",
            Shape::PiShape { .. } => "PiShape",
            Shape::Ramp { .. } => "Ramp",
            Shape::Rectangle { .. } => "Rectangle",
            Shape::Cosine { .. } => "Cosine",
            Shape::Concave { .. } => "Concave",
            Shape::Spike { .. } => "Spike",
            Shape::Points(_) => "Discrete",
            Shape::Constant(_) => "Constant",
            Shape::Linear(_) => "Linear",
            Shape::Function(_) => "Function",
        }
    }

    /// The numeric parameters in fuzzylite order (empty for `Points` and `Function`).
    pub fn parameters(&self) -> Vec<f64> {
        match self {
            Shape::Triangle { a, b, c } => vec![*a, *b, *c],
            Shape::Trapezoid { a, b, c, d } | Shape::PiShape { a, b, c, d } => vec![*a, *b, *c, *d],
            Shape::Gaussian { mean, sd } => vec![*mean, *sd],
            Shape::GaussianProduct {
                mean_a,
                sd_a,
                mean_b,
                sd_b,
            } => vec![*mean_a, *sd_a, *mean_b, *sd_b],
            Shape::Bell {
                center,
                width,
                slope,
            } => vec![*center, *width, *slope],
            Shape::Sigmoid { inflection, slope } => vec![*inflection, *slope],
            Shape::SigmoidDifference {
                left,
                rising,
                falling,
                right,
            }
            | Shape::SigmoidProduct {
                left,
                rising,
                falling,
                right,
            } => vec![*left, *rising, *falling, *right],
            Shape::SShape { start, end }
            | Shape::ZShape { start, end }
            | Shape::Ramp { start, end }
            | Shape::Rectangle { start, end } => vec![*start, *end],
            Shape::Cosine { center, width } | Shape::Spike { center, width } => {
                vec![*center, *width]
            }
            Shape::Concave { inflection, end } => vec![*inflection, *end],
            Shape::Constant(c) => vec![*c],
            Shape::Linear(c) => c.clone(),
            Shape::Points(_) | Shape::Function(_) => Vec::new(),
        }
    }

    /// Builds a shape from a name and its parameters. Accepts fuzzylite
    /// class names (case-insensitive) and the short names of IEC 61131-7 /
    /// jFuzzyLogic FCL (`trian a b c`, `trape a b c d`, `gauss mean sd`,
    /// `gbell width slope center`, `sigm slope inflection`, `dsigm`, `singleton x`).
    /// One extra trailing parameter is a height (fuzzylite convention).
    ///
    /// Returns the shape and its height.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] for an unknown name, a wrong number of
    /// parameters, or invalid parameters.
    pub fn from_name(name: &str, p: &[f64]) -> Result<(Shape, f64)> {
        let lower = name.to_ascii_lowercase();
        let (need, shape_name): (usize, &'static str) = match lower.as_str() {
            "triangle" | "trian" | "trimf" => (3, "Triangle"),
            "trapezoid" | "trape" | "trapmf" => (4, "Trapezoid"),
            "gaussian" | "gauss" => (2, "Gaussian"),
            "gaussianproduct" | "gauss2" => (4, "GaussianProduct"),
            "bell" => (3, "Bell"),
            "gbell" => (3, "gbell"),
            "sigmoid" => (2, "Sigmoid"),
            "sigm" => (2, "sigm"),
            "sigmoiddifference" | "dsigm" => (4, "SigmoidDifference"),
            "sigmoidproduct" | "psigm" => (4, "SigmoidProduct"),
            "sshape" => (2, "SShape"),
            "zshape" => (2, "ZShape"),
            "pishape" => (4, "PiShape"),
            "ramp" => (2, "Ramp"),
            "rectangle" => (2, "Rectangle"),
            "cosine" => (2, "Cosine"),
            "concave" => (2, "Concave"),
            "spike" => (2, "Spike"),
            "constant" | "singleton" => (1, "Constant"),
            "linear" => {
                if p.is_empty() {
                    return Err(bad("Linear", "needs at least one coefficient"));
                }
                let s = Shape::Linear(p.to_vec());
                s.validate()?;
                return Ok((s, 1.0));
            }
            _ => {
                return Err(Error::InvalidShape {
                    shape: "?",
                    reason: format!("unknown membership function `{name}`"),
                });
            }
        };
        if p.len() != need && p.len() != need + 1 {
            return Err(Error::InvalidShape {
                shape: if shape_name == "gbell" {
                    "Bell"
                } else if shape_name == "sigm" {
                    "Sigmoid"
                } else {
                    shape_name
                },
                reason: format!(
                    "needs {need} parameters (and optionally a height), got {}",
                    p.len()
                ),
            });
        }
        let height = if p.len() > need { p[need] } else { 1.0 };
        let shape = match shape_name {
            "Triangle" => Shape::Triangle {
                a: p[0],
                b: p[1],
                c: p[2],
            },
            "Trapezoid" => Shape::Trapezoid {
                a: p[0],
                b: p[1],
                c: p[2],
                d: p[3],
            },
            "Gaussian" => Shape::Gaussian {
                mean: p[0],
                sd: p[1],
            },
            "GaussianProduct" => Shape::GaussianProduct {
                mean_a: p[0],
                sd_a: p[1],
                mean_b: p[2],
                sd_b: p[3],
            },
            "Bell" => Shape::Bell {
                center: p[0],
                width: p[1],
                slope: p[2],
            },
            "gbell" => Shape::Bell {
                width: p[0],
                slope: p[1],
                center: p[2],
            },
            "Sigmoid" => Shape::Sigmoid {
                inflection: p[0],
                slope: p[1],
            },
            "sigm" => Shape::Sigmoid {
                slope: p[0],
                inflection: p[1],
            },
            "SigmoidDifference" => Shape::SigmoidDifference {
                left: p[0],
                rising: p[1],
                falling: p[2],
                right: p[3],
            },
            "SigmoidProduct" => Shape::SigmoidProduct {
                left: p[0],
                rising: p[1],
                falling: p[2],
                right: p[3],
            },
            "SShape" => Shape::SShape {
                start: p[0],
                end: p[1],
            },
            "ZShape" => Shape::ZShape {
                start: p[0],
                end: p[1],
            },
            "PiShape" => Shape::PiShape {
                a: p[0],
                b: p[1],
                c: p[2],
                d: p[3],
            },
            "Ramp" => Shape::Ramp {
                start: p[0],
                end: p[1],
            },
            "Rectangle" => Shape::Rectangle {
                start: p[0],
                end: p[1],
            },
            "Cosine" => Shape::Cosine {
                center: p[0],
                width: p[1],
            },
            "Concave" => Shape::Concave {
                inflection: p[0],
                end: p[1],
            },
            "Spike" => Shape::Spike {
                center: p[0],
                width: p[1],
            },
            _ => Shape::Constant(p[0]),
        };
        shape.validate()?;
        Ok((shape, height))
    }

    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] saying what is wrong.
    pub fn validate(&self) -> Result<()> {
        let name = self.name();
        if !matches!(self, Shape::Points(_) | Shape::Function(_))
            && self.parameters().iter().any(|p| !p.is_finite())
        {
            return Err(bad(name, "parameters must be finite"));
        }
        let problem: Option<String> = match *self {
            Shape::Triangle { a, b, c } => (!(a <= b && b <= c && a < c))
                .then(|| format!("needs a <= b <= c and a < c, got {a} {b} {c}")),
            Shape::Trapezoid { a, b, c, d } => (!(a <= b && b <= c && c <= d && a < d))
                .then(|| format!("needs a <= b <= c <= d and a < d, got {a} {b} {c} {d}")),
            Shape::PiShape { a, b, c, d } => (!(a < b && b <= c && c < d))
                .then(|| format!("needs a < b <= c < d, got {a} {b} {c} {d}")),
            Shape::Gaussian { sd, .. } => {
                (sd <= 0.0).then(|| format!("standard deviation must be > 0, got {sd}"))
            }
            Shape::GaussianProduct { sd_a, sd_b, .. } => {
                (sd_a <= 0.0 || sd_b <= 0.0).then(|| "standard deviations must be > 0".to_string())
            }
            Shape::Bell { width, slope, .. } => (width <= 0.0 || slope <= 0.0)
                .then(|| format!("width and slope must be > 0, got {width} {slope}")),
            Shape::SShape { start, end }
            | Shape::ZShape { start, end }
            | Shape::Rectangle { start, end } => {
                (start >= end).then(|| format!("needs start < end, got {start} {end}"))
            }
            Shape::Ramp { start, end } => {
                (start == end).then(|| "start and end must differ".to_string())
            }
            Shape::Cosine { width, .. } | Shape::Spike { width, .. } => {
                (width <= 0.0).then(|| format!("width must be > 0, got {width}"))
            }
            Shape::Concave { inflection, end } => {
                (inflection == end).then(|| "inflection and end must differ".to_string())
            }
            Shape::Points(ref pts) => points_problem(pts),
            Shape::Linear(ref c) => c
                .is_empty()
                .then(|| "needs at least one coefficient".to_string()),
            _ => None,
        };
        if let Some(reason) = problem {
            return Err(bad(name, reason));
        }
        Ok(())
    }

    /// True for Takagi-Sugeno terms (`Constant`, `Linear`, `Function`).
    pub fn is_takagi_sugeno(&self) -> bool {
        matches!(
            self,
            Shape::Constant(_) | Shape::Linear(_) | Shape::Function(_)
        )
    }

    /// The membership of `x` (before height). For Takagi-Sugeno terms:
    /// `Constant` gives its value, `Linear` and `Function` give NaN (they
    /// need the system's inputs; see [`crate::Engine`]).
    pub fn membership(&self, x: f64) -> f64 {
        if x.is_nan() {
            return f64::NAN;
        }
        match *self {
            Shape::Triangle { a, b, c } => {
                if x < a || x > c {
                    0.0
                } else if x == b {
                    1.0
                } else if x < b {
                    (x - a) / (b - a)
                } else {
                    (c - x) / (c - b)
                }
            }
            Shape::Trapezoid { a, b, c, d } => {
                if x < a || x > d {
                    0.0
                } else if x < b {
                    ((x - a) / (b - a)).min(1.0)
                } else if x <= c {
                    1.0
                } else if x < d {
                    (d - x) / (d - c)
                } else {
                    0.0
                }
            }
            Shape::Gaussian { mean, sd } => (-(x - mean) * (x - mean) / (2.0 * sd * sd)).exp(),
            Shape::GaussianProduct {
                mean_a,
                sd_a,
                mean_b,
                sd_b,
            } => {
                let a = if x <= mean_a {
                    (-(x - mean_a) * (x - mean_a) / (2.0 * sd_a * sd_a)).exp()
                } else {
                    1.0
                };
                let b = if x >= mean_b {
                    (-(x - mean_b) * (x - mean_b) / (2.0 * sd_b * sd_b)).exp()
                } else {
                    1.0
                };
                a * b
            }
            Shape::Bell {
                center,
                width,
                slope,
            } => 1.0 / (1.0 + ((x - center) / width).abs().powf(2.0 * slope)),
            Shape::Sigmoid { inflection, slope } => 1.0 / (1.0 + (-slope * (x - inflection)).exp()),
            Shape::SigmoidDifference {
                left,
                rising,
                falling,
                right,
            } => {
                let a = 1.0 / (1.0 + (-rising * (x - left)).exp());
                let b = 1.0 / (1.0 + (-falling * (x - right)).exp());
                (a - b).abs()
            }
            Shape::SigmoidProduct {
                left,
                rising,
                falling,
                right,
            } => {
                let a = 1.0 / (1.0 + (-rising * (x - left)).exp());
                let b = 1.0 / (1.0 + (-falling * (x - right)).exp());
                a * b
            }
            Shape::SShape { start, end } => {
                let avg = 0.5 * (start + end);
                let d = end - start;
                if x <= start {
                    0.0
                } else if x <= avg {
                    2.0 * ((x - start) / d).powi(2)
                } else if x < end {
                    1.0 - 2.0 * ((x - end) / d).powi(2)
                } else {
                    1.0
                }
            }
            Shape::ZShape { start, end } => {
                let avg = 0.5 * (start + end);
                let d = end - start;
                if x <= start {
                    1.0
                } else if x <= avg {
                    1.0 - 2.0 * ((x - start) / d).powi(2)
                } else if x < end {
                    2.0 * ((x - end) / d).powi(2)
                } else {
                    0.0
                }
            }
            Shape::PiShape { a, b, c, d } => {
                let ab = 0.5 * (a + b);
                let cd = 0.5 * (c + d);
                if x <= a {
                    0.0
                } else if x <= ab {
                    2.0 * ((x - a) / (b - a)).powi(2)
                } else if x < b {
                    1.0 - 2.0 * ((x - b) / (b - a)).powi(2)
                } else if x <= c {
                    1.0
                } else if x <= cd {
                    1.0 - 2.0 * ((x - c) / (d - c)).powi(2)
                } else if x < d {
                    2.0 * ((x - d) / (d - c)).powi(2)
                } else {
                    0.0
                }
            }
            Shape::Ramp { start, end } => {
                if start < end {
                    if x <= start {
                        0.0
                    } else if x >= end {
                        1.0
                    } else {
                        (x - start) / (end - start)
                    }
                } else if x >= start {
                    0.0
                } else if x <= end {
                    1.0
                } else {
                    (start - x) / (start - end)
                }
            }
            Shape::Rectangle { start, end } => {
                if x < start || x > end {
                    0.0
                } else {
                    1.0
                }
            }
            Shape::Cosine { center, width } => {
                if x < center - 0.5 * width || x > center + 0.5 * width {
                    0.0
                } else {
                    0.5 * (1.0 + (2.0 / width * core::f64::consts::PI * (x - center)).cos())
                }
            }
            Shape::Concave { inflection, end } => {
                if inflection <= end {
                    if x < end {
                        (end - inflection) / (2.0 * end - inflection - x)
                    } else {
                        1.0
                    }
                } else if x > end {
                    (inflection - end) / (inflection - 2.0 * end + x)
                } else {
                    1.0
                }
            }
            Shape::Spike { center, width } => (-(10.0 / width * (x - center)).abs()).exp(),
            Shape::Points(ref pts) => points_value(pts, x),
            Shape::Constant(c) => c,
            Shape::Linear(_) | Shape::Function(_) => f64::NAN,
        }
    }

    /// For piecewise-linear shapes, their points (membership constant beyond
    /// the first and last one); `None` for curved shapes.
    pub fn piecewise_linear(&self) -> Option<Vec<(f64, f64)>> {
        Some(match *self {
            Shape::Triangle { a, b, c } => vec![(a, 0.0), (b, 1.0), (c, 0.0)],
            Shape::Trapezoid { a, b, c, d } => vec![(a, 0.0), (b, 1.0), (c, 1.0), (d, 0.0)],
            Shape::Ramp { start, end } => {
                if start < end {
                    vec![(start, 0.0), (end, 1.0)]
                } else {
                    vec![(end, 1.0), (start, 0.0)]
                }
            }
            Shape::Rectangle { start, end } => {
                vec![(start, 0.0), (start, 1.0), (end, 1.0), (end, 0.0)]
            }
            Shape::Points(ref p) => p.clone(),
            _ => return None,
        })
    }

    /// Abscissae where a curved shape's formula changes or has a kink
    /// (used to split integration intervals).
    pub(crate) fn kinks(&self) -> Vec<f64> {
        match *self {
            Shape::GaussianProduct { mean_a, mean_b, .. } => vec![mean_a, mean_b],
            Shape::SShape { start, end } | Shape::ZShape { start, end } => {
                vec![start, 0.5 * (start + end), end]
            }
            Shape::PiShape { a, b, c, d } => vec![a, 0.5 * (a + b), b, c, 0.5 * (c + d), d],
            Shape::Cosine { center, width } => vec![center - 0.5 * width, center + 0.5 * width],
            Shape::Concave { end, .. } => vec![end],
            Shape::Spike { center, .. } | Shape::Bell { center, .. } => vec![center],
            Shape::SigmoidDifference { left, right, .. } => vec![0.5 * (left + right)],
            _ => self
                .piecewise_linear()
                .map(|p| p.iter().map(|q| q.0).collect())
                .unwrap_or_default(),
        }
    }
}

fn points_problem(pts: &[(f64, f64)]) -> Option<String> {
    if pts.len() < 2 {
        return Some("needs at least two points".into());
    }
    if pts.len() > MAX_POINTS {
        return Some(format!(
            "has {} points, more than MAX_POINTS ({MAX_POINTS})",
            pts.len()
        ));
    }
    for (i, &(x, y)) in pts.iter().enumerate() {
        if !x.is_finite() || !(0.0..=1.0).contains(&y) {
            return Some(format!(
                "point {} ({x}, {y}): x must be finite and membership in [0, 1]",
                i + 1
            ));
        }
        if i > 0 && x < pts[i - 1].0 {
            return Some(format!("point {}: x decreases", i + 1));
        }
        if i > 1 && x == pts[i - 1].0 && x == pts[i - 2].0 {
            return Some(format!("point {}: three points with the same x", i + 1));
        }
    }
    None
}

/// Linear interpolation through sorted points, constant beyond the ends; at
/// a jump (two equal x), the value on the right.
#[inline]
pub(crate) fn points_value(pts: &[(f64, f64)], x: f64) -> f64 {
    let n = pts.len();
    if x < pts[0].0 {
        return pts[0].1;
    }
    if x >= pts[n - 1].0 {
        return pts[n - 1].1;
    }
    // first index with pts[i].0 > x; 1 <= i <= n - 1
    let i = pts.partition_point(|p| p.0 <= x);
    let (x0, y0) = pts[i - 1];
    let (x1, y1) = pts[i];
    y0 + (y1 - y0) * (x - x0) / (x1 - x0)
}

/// A linguistic term: a name and a membership function, scaled by a height.
#[derive(Debug, Clone, PartialEq)]
pub struct Term {
    name: String,
    shape: Shape,
    height: f64,
}

impl Term {
    /// A term of height 1.
    ///
    /// # Errors
    /// [`Error::InvalidShape`] if the shape's parameters are invalid, or
    /// [`Error::InvalidVariable`] if the name is not a word.
    pub fn new(name: impl Into<String>, shape: Shape) -> Result<Term> {
        Term::with_height(name, shape, 1.0)
    }

    /// A term whose membership is `height` times the shape's.
    ///
    /// # Errors
    /// As [`Term::new`], and if `height` is not within `[0, 1]`.
    pub fn with_height(name: impl Into<String>, shape: Shape, height: f64) -> Result<Term> {
        let name = name.into();
        check_name(&name)?;
        shape.validate()?;
        if !(0.0..=1.0).contains(&height) {
            return Err(bad(
                shape.name(),
                format!("height must be in [0, 1], got {height}"),
            ));
        }
        if height != 1.0 && (shape.is_takagi_sugeno() || matches!(shape, Shape::Points(_))) {
            return Err(bad(shape.name(), "this shape takes no height"));
        }
        Ok(Term {
            name,
            shape,
            height,
        })
    }

    /// The term's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Its membership function.
    pub fn shape(&self) -> &Shape {
        &self.shape
    }

    /// Its height (1 unless given).
    pub fn height(&self) -> f64 {
        self.height
    }

    /// The membership of `x`: height times the shape's membership.
    #[inline]
    pub fn membership(&self, x: f64) -> f64 {
        let m = self.shape.membership(x);
        if self.height == 1.0 {
            m
        } else {
            self.height * m
        }
    }
}

/// Names of variables and terms: a letter or `_`, then letters, digits, `_`.
pub(crate) fn check_name(name: &str) -> Result<()> {
    let mut chars = name.chars();
    let ok = chars.next().is_some_and(|c| c.is_alphabetic() || c == '_')
        && chars.all(|c| c.is_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(Error::InvalidVariable {
            variable: name.to_string(),
            reason: "a name must be a letter or `_` followed by letters, digits or `_`".into(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn mu(s: Shape, x: f64) -> f64 {
        s.validate().unwrap();
        s.membership(x)
    }

    #[test]
    fn linear_shapes_by_hand() {
        let t = Shape::triangle(0.0, 1.0, 3.0).unwrap();
        assert_abs_diff_eq!(t.membership(0.5), 0.5);
        assert_abs_diff_eq!(t.membership(2.0), 0.5);
        assert_abs_diff_eq!(t.membership(1.0), 1.0);
        assert_abs_diff_eq!(t.membership(-1.0), 0.0);
        assert_abs_diff_eq!(t.membership(3.5), 0.0);
        let t = Shape::trapezoid(0.0, 1.0, 2.0, 4.0).unwrap();
        assert_abs_diff_eq!(t.membership(0.25), 0.25);
        assert_abs_diff_eq!(t.membership(1.5), 1.0);
        assert_abs_diff_eq!(t.membership(3.0), 0.5);
        assert_abs_diff_eq!(t.membership(4.5), 0.0);
        assert_abs_diff_eq!(
            mu(
                Shape::Ramp {
                    start: 1.0,
                    end: 3.0
                },
                2.5
            ),
            0.75
        );
        assert_abs_diff_eq!(
            mu(
                Shape::Ramp {
                    start: 1.0,
                    end: 3.0
                },
                9.0
            ),
            1.0
        );
        assert_abs_diff_eq!(
            mu(
                Shape::Ramp {
                    start: 3.0,
                    end: 1.0
                },
                2.5
            ),
            0.25
        );
        assert_abs_diff_eq!(
            mu(
                Shape::Ramp {
                    start: 3.0,
                    end: 1.0
                },
                0.0
            ),
            1.0
        );
        assert_abs_diff_eq!(
            mu(
                Shape::Rectangle {
                    start: 1.0,
                    end: 2.0
                },
                1.5
            ),
            1.0
        );
        assert_abs_diff_eq!(
            mu(
                Shape::Rectangle {
                    start: 1.0,
                    end: 2.0
                },
                2.5
            ),
            0.0
        );
        let p = Shape::points(&[(0.0, 1.0), (1.0, 1.0), (2.0, 0.8), (5.0, 0.0)]).unwrap();
        assert_abs_diff_eq!(p.membership(-3.0), 1.0);
        assert_abs_diff_eq!(p.membership(1.5), 0.9, epsilon = 1e-15);
        assert_abs_diff_eq!(p.membership(3.5), 0.4, epsilon = 1e-15);
        assert_abs_diff_eq!(p.membership(7.0), 0.0);
        // a jump: the right-hand value at the jump itself
        let p = Shape::points(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (2.0, 1.0)]).unwrap();
        assert_abs_diff_eq!(p.membership(1.0), 1.0);
        assert_abs_diff_eq!(p.membership(0.999), 0.0);
    }

    #[test]
    fn curved_shapes_by_hand() {
        // exp(-1/2) one sd from the mean
        assert_abs_diff_eq!(
            mu(Shape::Gaussian { mean: 1.0, sd: 2.0 }, 3.0),
            (-0.5f64).exp(),
            epsilon = 1e-15
        );
        let g2 = Shape::GaussianProduct {
            mean_a: 1.0,
            sd_a: 0.5,
            mean_b: 2.0,
            sd_b: 1.0,
        };
        assert_abs_diff_eq!(mu(g2.clone(), 1.5), 1.0);
        assert_abs_diff_eq!(mu(g2.clone(), 0.5), (-0.5f64).exp(), epsilon = 1e-15);
        assert_abs_diff_eq!(mu(g2, 4.0), (-2.0f64).exp(), epsilon = 1e-15);
        // bell: at center +- width, 1/2; at center + 2 width with slope 1: 1/(1+4)
        let b = Shape::bell(0.0, 2.0, 1.0).unwrap();
        assert_abs_diff_eq!(b.membership(2.0), 0.5, epsilon = 1e-15);
        assert_abs_diff_eq!(b.membership(4.0), 0.2, epsilon = 1e-15);
        assert_abs_diff_eq!(b.membership(0.0), 1.0);
        let s = Shape::sigmoid(1.0, 2.0).unwrap();
        assert_abs_diff_eq!(s.membership(1.0), 0.5);
        assert_abs_diff_eq!(
            s.membership(1.5),
            1.0 / (1.0 + (-1.0f64).exp()),
            epsilon = 1e-15
        );
        let sd = Shape::SigmoidDifference {
            left: 0.0,
            rising: 10.0,
            falling: 10.0,
            right: 2.0,
        };
        let l = 1.0 / (1.0 + (-10.0f64).exp());
        let r = 1.0 / (1.0 + (10.0f64).exp());
        assert_abs_diff_eq!(mu(sd, 1.0), l - r, epsilon = 1e-15);
        let sp = Shape::SigmoidProduct {
            left: 0.0,
            rising: 10.0,
            falling: -10.0,
            right: 2.0,
        };
        assert_abs_diff_eq!(mu(sp, 1.0), l * l, epsilon = 1e-15);
        // S: 2((x-a)/(b-a))^2 up to the middle, then 1 - 2((x-b)/(b-a))^2
        let s = Shape::SShape {
            start: 0.0,
            end: 4.0,
        };
        assert_abs_diff_eq!(mu(s.clone(), 1.0), 0.125);
        assert_abs_diff_eq!(mu(s.clone(), 3.0), 0.875);
        assert_abs_diff_eq!(mu(s.clone(), 2.0), 0.5);
        assert_abs_diff_eq!(mu(s, 5.0), 1.0);
        let z = Shape::ZShape {
            start: 0.0,
            end: 4.0,
        };
        assert_abs_diff_eq!(mu(z.clone(), 1.0), 0.875);
        assert_abs_diff_eq!(mu(z.clone(), 3.0), 0.125);
        assert_abs_diff_eq!(mu(z, -1.0), 1.0);
        let pi = Shape::PiShape {
            a: 0.0,
            b: 4.0,
            c: 5.0,
            d: 9.0,
        };
        assert_abs_diff_eq!(mu(pi.clone(), 1.0), 0.125);
        assert_abs_diff_eq!(mu(pi.clone(), 4.5), 1.0);
        assert_abs_diff_eq!(mu(pi.clone(), 8.0), 0.125);
        assert_abs_diff_eq!(mu(pi, 10.0), 0.0);
        let c = Shape::Cosine {
            center: 1.0,
            width: 2.0,
        };
        assert_abs_diff_eq!(mu(c.clone(), 1.0), 1.0);
        assert_abs_diff_eq!(mu(c.clone(), 1.5), 0.5, epsilon = 1e-15);
        assert_abs_diff_eq!(mu(c.clone(), 2.0), 0.0, epsilon = 1e-15);
        assert_abs_diff_eq!(mu(c, 2.5), 0.0);
        // concave increasing: (e - i)/(2e - i - x); at x = i it is 1/2
        let cv = Shape::Concave {
            inflection: 1.0,
            end: 2.0,
        };
        assert_abs_diff_eq!(mu(cv.clone(), 1.0), 0.5);
        assert_abs_diff_eq!(mu(cv.clone(), 0.0), 1.0 / 3.0, epsilon = 1e-15);
        assert_abs_diff_eq!(mu(cv, 3.0), 1.0);
        let cv = Shape::Concave {
            inflection: 2.0,
            end: 1.0,
        };
        assert_abs_diff_eq!(mu(cv.clone(), 2.0), 0.5);
        assert_abs_diff_eq!(mu(cv, 0.0), 1.0);
        let sp = Shape::Spike {
            center: 0.0,
            width: 10.0,
        };
        assert_abs_diff_eq!(mu(sp, -1.0), (-1.0f64).exp(), epsilon = 1e-15);
        assert_abs_diff_eq!(mu(Shape::Constant(0.3), 7.0), 0.3);
        let h = Term::with_height("t", Shape::triangle(0.0, 1.0, 2.0).unwrap(), 0.5).unwrap();
        assert_abs_diff_eq!(h.membership(0.5), 0.25);
    }

    #[test]
    fn invalid_shapes_are_errors() {
        assert!(Shape::triangle(1.0, 0.0, 2.0).is_err());
        assert!(Shape::triangle(0.0, 0.0, 0.0).is_err());
        assert!(Shape::triangle(0.0, f64::NAN, 1.0).is_err());
        assert!(Shape::trapezoid(0.0, 2.0, 1.0, 3.0).is_err());
        assert!(Shape::gaussian(0.0, 0.0).is_err());
        assert!(Shape::bell(0.0, -1.0, 1.0).is_err());
        assert!(Shape::ramp(1.0, 1.0).is_err());
        assert!(Shape::points(&[(0.0, 0.5)]).is_err());
        assert!(Shape::points(&[(1.0, 0.5), (0.0, 0.5)]).is_err());
        assert!(Shape::points(&[(0.0, 1.5), (1.0, 0.5)]).is_err());
        assert!(
            Shape::SShape {
                start: 1.0,
                end: 1.0
            }
            .validate()
            .is_err()
        );
        assert!(
            Shape::Cosine {
                center: 0.0,
                width: 0.0
            }
            .validate()
            .is_err()
        );
        assert!(Term::new("9lives", Shape::Constant(1.0)).is_err());
        assert!(Term::with_height("t", Shape::triangle(0.0, 1.0, 2.0).unwrap(), 1.5).is_err());
        assert!(Shape::from_name("Triangle", &[0.0, 1.0]).is_err());
        assert!(Shape::from_name("Wobble", &[0.0, 1.0]).is_err());
        let (s, h) = Shape::from_name("trian", &[0.0, 1.0, 2.0, 0.5]).unwrap();
        assert_eq!(s, Shape::triangle(0.0, 1.0, 2.0).unwrap());
        assert_eq!(h, 0.5);
        let (s, _) = Shape::from_name("gbell", &[2.0, 3.0, 1.0]).unwrap();
        assert_eq!(
            s,
            Shape::Bell {
                center: 1.0,
                width: 2.0,
                slope: 3.0
            }
        );
    }
}
