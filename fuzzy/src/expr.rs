//! A small arithmetic expression language for `Function` terms
//! (`sin(inputX)/inputX`, `fabs(outputFx - trueFx)`).
//!
//! Grammar (usual precedence, `^` right-associative, unary minus binds
//! tighter than `*` but looser than `^`):
//!
//! ```text
//! expr   := term (('+' | '-') term)*
//! term   := unary (('*' | '/' | '%') unary)*
//! unary  := ('-' | '+') unary | power
//! power  := atom ('^' unary)?
//! atom   := number | name | name '(' expr (',' expr)* ')' | '(' expr ')'
//! ```
//!
//! Functions: `sin cos tan asin acos atan sinh cosh tanh exp log (natural)
//! log10 log2 sqrt cbrt fabs abs floor ceil round` and, with two arguments,
//! `pow atan2 fmod min max`. Constants: `pi`, `e`. Any other name is a
//! variable, bound to a system's input or output when an engine is built.

use crate::error::{Error, Result};
use crate::limits::{
    MAX_EXPRESSION_BYTES, MAX_EXPRESSION_DEPTH, MAX_EXPRESSION_STACK as MAX_STACK,
};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Op {
    Const(f64),
    Var(usize),
    Neg,
    Add,
    Sub,
    Mul,
    Div,
    Rem,
    Pow,
    F1(F1),
    F2(F2),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum F1 {
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Exp,
    Ln,
    Log10,
    Log2,
    Sqrt,
    Cbrt,
    Abs,
    Floor,
    Ceil,
    Round,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum F2 {
    Pow,
    Atan2,
    Fmod,
    Min,
    Max,
}

fn f1(name: &str) -> Option<F1> {
    Some(match name {
        "sin" => F1::Sin,
        "cos" => F1::Cos,
        "tan" => F1::Tan,
        "asin" => F1::Asin,
        "acos" => F1::Acos,
        "atan" => F1::Atan,
        "sinh" => F1::Sinh,
        "cosh" => F1::Cosh,
        "tanh" => F1::Tanh,
        "exp" => F1::Exp,
        "log" | "ln" => F1::Ln,
        "log10" => F1::Log10,
        "log2" => F1::Log2,
        "sqrt" => F1::Sqrt,
        "cbrt" => F1::Cbrt,
        "fabs" | "abs" => F1::Abs,
        "floor" => F1::Floor,
        "ceil" => F1::Ceil,
        "round" => F1::Round,
        _ => return None,
    })
}

fn f2(name: &str) -> Option<F2> {
    Some(match name {
        "pow" => F2::Pow,
        "atan2" => F2::Atan2,
        "fmod" => F2::Fmod,
        "min" => F2::Min,
        "max" => F2::Max,
        _ => return None,
    })
}

/// A parsed arithmetic expression, compiled to postfix form.
///
/// Two expressions are equal when their texts are equal.
#[derive(Debug, Clone)]
pub struct Expression {
    text: String,
    ops: Vec<Op>,
    variables: Vec<String>,
}

impl PartialEq for Expression {
    fn eq(&self, other: &Self) -> bool {
        self.text == other.text
    }
}

impl core::fmt::Display for Expression {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(&self.text)
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Sym(char),
}

struct Parser<'a> {
    text: &'a str,
    toks: Vec<(Tok, usize)>,
    pos: usize,
    ops: Vec<Op>,
    variables: Vec<String>,
    /// `unary` calls active: every nesting (parenthesis, call, sign, power) passes one.
    depth: usize,
}

impl Expression {
    /// Parses an expression.
    ///
    /// # Errors
    /// [`Error::Expression`] with the column of the offending token, also
    /// for an expression nesting deeper than
    /// [`MAX_EXPRESSION_DEPTH`] or
    /// needing more than [`MAX_EXPRESSION_STACK`](crate::limits::MAX_EXPRESSION_STACK) values at once,
    /// or longer than [`MAX_EXPRESSION_BYTES`] (its start is quoted).
    pub fn parse(text: &str) -> Result<Expression> {
        if text.len() > MAX_EXPRESSION_BYTES {
            let start: String = text.chars().take(40).collect();
            return Err(Error::Expression {
                expression: format!("{start}..."),
                column: 1,
                message: format!(
                    "{} bytes long, above the limit of {MAX_EXPRESSION_BYTES} \
                     (MAX_EXPRESSION_BYTES)",
                    text.len()
                ),
            });
        }
        let toks = tokenize(text)?;
        let mut p = Parser {
            text,
            toks,
            pos: 0,
            ops: Vec::new(),
            variables: Vec::new(),
            depth: 0,
        };
        if p.toks.is_empty() {
            return Err(p.err(1, "empty expression".into()));
        }
        p.expr()?;
        if let Some((t, c)) = p.toks.get(p.pos) {
            return Err(p.err(*c, format!("unexpected `{}`", show(t))));
        }
        // Check the stack depth once, so that evaluation can use a fixed array.
        let mut depth: usize = 0;
        let mut max_depth = 0;
        for op in &p.ops {
            match op {
                Op::Const(_) | Op::Var(_) => depth += 1,
                Op::Neg | Op::F1(_) => {}
                _ => depth -= 1,
            }
            max_depth = max_depth.max(depth);
        }
        if max_depth > MAX_STACK {
            return Err(p.err(
                1,
                format!(
                    "expression needs more than {MAX_STACK} values at once (MAX_EXPRESSION_STACK)"
                ),
            ));
        }
        Ok(Expression {
            text: text.trim().to_string(),
            ops: p.ops,
            variables: p.variables,
        })
    }

    /// The expression's text (trimmed).
    pub fn text(&self) -> &str {
        &self.text
    }

    /// The names of the variables it uses, in order of first appearance.
    pub fn variables(&self) -> &[String] {
        &self.variables
    }

    /// Evaluates the expression; `value(i)` gives the value of `variables()[i]`.
    pub fn eval(&self, value: impl Fn(usize) -> f64) -> f64 {
        let mut stack = [0.0f64; MAX_STACK];
        let mut n = 0usize;
        for op in &self.ops {
            match *op {
                Op::Const(c) => {
                    stack[n] = c;
                    n += 1;
                }
                Op::Var(i) => {
                    stack[n] = value(i);
                    n += 1;
                }
                Op::Neg => stack[n - 1] = -stack[n - 1],
                Op::F1(f) => {
                    let x = stack[n - 1];
                    stack[n - 1] = match f {
                        F1::Sin => x.sin(),
                        F1::Cos => x.cos(),
                        F1::Tan => x.tan(),
                        F1::Asin => x.asin(),
                        F1::Acos => x.acos(),
                        F1::Atan => x.atan(),
                        F1::Sinh => x.sinh(),
                        F1::Cosh => x.cosh(),
                        F1::Tanh => x.tanh(),
                        F1::Exp => x.exp(),
                        F1::Ln => x.ln(),
                        F1::Log10 => x.log10(),
                        F1::Log2 => x.log2(),
                        F1::Sqrt => x.sqrt(),
                        F1::Cbrt => x.cbrt(),
                        F1::Abs => x.abs(),
                        F1::Floor => x.floor(),
                        F1::Ceil => x.ceil(),
                        F1::Round => x.round(),
                    };
                }
                _ => {
                    let b = stack[n - 1];
                    let a = stack[n - 2];
                    n -= 1;
                    stack[n - 1] = match *op {
                        Op::Add => a + b,
                        Op::Sub => a - b,
                        Op::Mul => a * b,
                        Op::Div => a / b,
                        Op::Rem | Op::F2(F2::Fmod) => a % b,
                        Op::Pow | Op::F2(F2::Pow) => a.powf(b),
                        Op::F2(F2::Atan2) => a.atan2(b),
                        Op::F2(F2::Min) => a.min(b),
                        Op::F2(F2::Max) => a.max(b),
                        _ => unreachable!("unary operators handled above"),
                    };
                }
            }
        }
        if n == 1 { stack[0] } else { f64::NAN }
    }
}

fn show(t: &Tok) -> String {
    match t {
        Tok::Num(x) => x.to_string(),
        Tok::Name(s) => s.clone(),
        Tok::Sym(c) => c.to_string(),
    }
}

fn tokenize(text: &str) -> Result<Vec<(Tok, usize)>> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit()
            || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit))
        {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    i = j;
                    while i < chars.len() && chars[i].is_ascii_digit() {
                        i += 1;
                    }
                }
            }
            let s: String = chars[start..i].iter().collect();
            let v: f64 = s.parse().map_err(|_| Error::Expression {
                expression: text.to_string(),
                column: col,
                message: format!("bad number `{s}`"),
            })?;
            out.push((Tok::Num(v), col));
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len()
                && (chars[i].is_alphanumeric() || chars[i] == '_' || chars[i] == '.')
            {
                i += 1;
            }
            out.push((Tok::Name(chars[start..i].iter().collect()), col));
        } else if "+-*/%^(),".contains(c) {
            out.push((Tok::Sym(c), col));
            i += 1;
        } else {
            return Err(Error::Expression {
                expression: text.to_string(),
                column: col,
                message: format!("unexpected character `{c}`"),
            });
        }
    }
    Ok(out)
}

impl Parser<'_> {
    fn err(&self, column: usize, message: String) -> Error {
        Error::Expression {
            expression: self.text.to_string(),
            column,
            message,
        }
    }

    fn peek_sym(&self) -> Option<char> {
        match self.toks.get(self.pos) {
            Some((Tok::Sym(c), _)) => Some(*c),
            _ => None,
        }
    }

    fn column(&self) -> usize {
        self.toks
            .get(self.pos)
            .map_or(self.text.chars().count() + 1, |t| t.1)
    }

    fn expect(&mut self, c: char) -> Result<()> {
        if self.peek_sym() == Some(c) {
            self.pos += 1;
            Ok(())
        } else {
            let found = self
                .toks
                .get(self.pos)
                .map_or("end of expression".to_string(), |t| {
                    format!("`{}`", show(&t.0))
                });
            Err(self.err(self.column(), format!("expected `{c}`, found {found}")))
        }
    }

    fn expr(&mut self) -> Result<()> {
        self.term()?;
        while let Some(c @ ('+' | '-')) = self.peek_sym() {
            self.pos += 1;
            self.term()?;
            self.ops.push(if c == '+' { Op::Add } else { Op::Sub });
        }
        Ok(())
    }

    fn term(&mut self) -> Result<()> {
        self.unary()?;
        while let Some(c @ ('*' | '/' | '%')) = self.peek_sym() {
            self.pos += 1;
            self.unary()?;
            self.ops.push(match c {
                '*' => Op::Mul,
                '/' => Op::Div,
                _ => Op::Rem,
            });
        }
        Ok(())
    }

    fn unary(&mut self) -> Result<()> {
        if self.depth >= MAX_EXPRESSION_DEPTH {
            return Err(self.err(
                self.column(),
                format!(
                    "expression nests deeper than {MAX_EXPRESSION_DEPTH} levels (MAX_EXPRESSION_DEPTH)"
                ),
            ));
        }
        self.depth += 1;
        let r = self.unary_inner();
        self.depth -= 1;
        r
    }

    fn unary_inner(&mut self) -> Result<()> {
        match self.peek_sym() {
            Some('-') => {
                self.pos += 1;
                self.unary()?;
                self.ops.push(Op::Neg);
                Ok(())
            }
            Some('+') => {
                self.pos += 1;
                self.unary()
            }
            _ => self.power(),
        }
    }

    fn power(&mut self) -> Result<()> {
        self.atom()?;
        if self.peek_sym() == Some('^') {
            self.pos += 1;
            self.unary()?;
            self.ops.push(Op::Pow);
        }
        Ok(())
    }

    fn atom(&mut self) -> Result<()> {
        let col = self.column();
        let Some((tok, _)) = self.toks.get(self.pos).cloned() else {
            return Err(self.err(col, "unexpected end of expression".into()));
        };
        self.pos += 1;
        match tok {
            Tok::Num(v) => self.ops.push(Op::Const(v)),
            Tok::Sym('(') => {
                self.expr()?;
                self.expect(')')?;
            }
            Tok::Name(name) => {
                if self.peek_sym() == Some('(') {
                    self.pos += 1;
                    let mut args = 1;
                    self.expr()?;
                    while self.peek_sym() == Some(',') {
                        self.pos += 1;
                        self.expr()?;
                        args += 1;
                    }
                    self.expect(')')?;
                    let lower = name.to_ascii_lowercase();
                    match (args, f1(&lower), f2(&lower)) {
                        (1, Some(f), _) => self.ops.push(Op::F1(f)),
                        (2, _, Some(f)) => self.ops.push(Op::F2(f)),
                        (_, None, None) => {
                            return Err(self.err(col, format!("unknown function `{name}`")));
                        }
                        _ => {
                            return Err(self.err(
                                col,
                                format!("function `{name}` does not take {args} argument(s)"),
                            ));
                        }
                    }
                } else if name == "pi" {
                    self.ops.push(Op::Const(core::f64::consts::PI));
                } else if name == "e" {
                    self.ops.push(Op::Const(core::f64::consts::E));
                } else {
                    let idx = match self.variables.iter().position(|v| *v == name) {
                        Some(i) => i,
                        None => {
                            self.variables.push(name);
                            self.variables.len() - 1
                        }
                    };
                    self.ops.push(Op::Var(idx));
                }
            }
            Tok::Sym(c) => return Err(self.err(col, format!("unexpected `{c}`"))),
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_by_hand() {
        let e = Expression::parse("sin(inputX)/inputX").unwrap();
        assert_eq!(e.variables(), ["inputX"]);
        let v = e.eval(|_| 0.5);
        assert!((v - 0.5f64.sin() / 0.5).abs() < 1e-15);
        let e = Expression::parse("fabs(a - b)").unwrap();
        assert_eq!(e.eval(|i| [1.0, 3.5][i]), 2.5);
        let e = Expression::parse("2 + 3 * 4 ^ 2 ^ 0.5 - -1").unwrap();
        // 4^(2^0.5) = 4^1.41421356...
        let expect = 2.0 + 3.0 * 4f64.powf(2f64.sqrt()) + 1.0;
        assert!((e.eval(|_| 0.0) - expect).abs() < 1e-12);
        let e = Expression::parse("-x^2 + pow(x, 3) + max(1, 2) + 7 % 4").unwrap();
        assert_eq!(e.eval(|_| 2.0), -4.0 + 8.0 + 2.0 + 3.0);
        let e = Expression::parse("1.5e1 * (2 + 1)").unwrap();
        assert_eq!(e.eval(|_| 0.0), 45.0);
    }

    #[test]
    fn errors_have_columns() {
        let Err(Error::Expression { column, .. }) = Expression::parse("1 + ") else {
            panic!()
        };
        assert_eq!(column, 5);
        let Err(Error::Expression {
            column, message, ..
        }) = Expression::parse("2 * foo(3)")
        else {
            panic!()
        };
        assert_eq!(column, 5);
        assert!(message.contains("foo"));
        assert!(Expression::parse("(1 + 2").is_err());
        assert!(Expression::parse("1 2").is_err());
        assert!(Expression::parse("1 $ 2").is_err());
    }
}
