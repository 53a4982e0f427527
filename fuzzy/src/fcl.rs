//! Reading and writing IEC 61131-7 FCL (Fuzzy Control Language).
//!
//! Both dialects found in the wild are read:
//!
//! - terms as points `(x, y) (x, y) ...`, as a bare number (a singleton /
//!   Takagi-Sugeno constant), as a fuzzylite class name with parameters
//!   (`Triangle 0 0.5 1`, `Gaussian 3 0.2`, `Linear 1 2 0`,
//!   `Function sin(x)/x`) or as an IEC / jFuzzyLogic short name
//!   (`trian a b c`, `trape a b c d`, `gauss mean sd`, `gbell width slope center`,
//!   `sigm slope inflection`, `singleton x`) — see [`Shape::from_name`];
//! - `ACCU` in the `RULEBLOCK` (IEC: it applies to the outputs its rules
//!   conclude, unless their `DEFUZZIFY` sets one) or in `DEFUZZIFY` (fuzzylite);
//! - `METHOD : COG | COGS | COGSS | COA | BOA | MM | LM | RM` (also
//!   fuzzylite class names), `DEFAULT := value` or `DEFAULT := value | NC`
//!   (NC: hold the previous value), `RANGE := (min .. max)`;
//! - rules `RULE n : IF ... THEN ... [WITH w] [;]`, ending at `;` or at the
//!   end of the line; keywords in any case; `//`, `(* *)` and `/* */` comments.
//!
//! Without `DEFAULT`, an output's policy is [`NoFire::Error`]; without
//! `METHOD`, it is `COGS` if all its terms are Takagi-Sugeno terms, else `COG`;
//! without `RANGE`, the range spans the terms' parameters.
//!
//! [`write`](fn@write) produces FCL that [`load`] reads back to an equal [`System`]
//! (numbers are written in Rust's shortest round-trip form).

use crate::error::{Error, Result};
use crate::expr::Expression;
use crate::limits::{MAX_FCL_BYTES, MAX_RULES, MAX_TERMS, MAX_VARIABLES};
use crate::norm::{SNorm, TNorm};
use crate::rule::{Rule, Scope, parse_at};
use crate::system::{RuleBlock, System};
use crate::term::{Shape, Term};
use crate::variable::{Defuzzifier, InputVariable, NoFire, OutputVariable};
use core::fmt::Write as _;

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Num(f64),
    Sym(&'static str),
    Eof,
}

/// The FCL lexer. It borrows the text and walks it by byte offset (always
/// on a character boundary), decoding one or two characters ahead as it
/// goes: its own memory is a few words whatever the file's length, and the
/// only allocations are the tokens' and the raw lines' own text (each at
/// most a line of the file, dropped or kept in the system as it is read).
/// So reading a file takes memory linear in its bytes (the file itself),
/// plus what the system read from it holds.
struct Lexer<'a> {
    text: &'a str,
    /// Byte offset of the next character.
    pos: usize,
    line: usize,
    col: usize,
}

#[derive(Debug, Clone)]
struct Token {
    tok: Tok,
    line: usize,
    col: usize,
}

fn fcl_err(line: usize, column: usize, message: impl Into<String>) -> Error {
    Error::Fcl {
        line,
        column,
        message: message.into(),
    }
}

impl<'a> Lexer<'a> {
    /// The `k`-th character ahead (`k` is 0 or 1: decoding is linear in it).
    fn peek_char(&self, k: usize) -> Option<char> {
        self.text[self.pos..].chars().nth(k)
    }
    fn bump(&mut self) {
        if let Some(c) = self.peek_char(0) {
            self.pos += c.len_utf8();
            if c == '\n' {
                self.line += 1;
                self.col = 1;
            } else {
                self.col += 1;
            }
        }
    }
    fn skip_space(&mut self) -> Result<()> {
        loop {
            match (self.peek_char(0), self.peek_char(1)) {
                (Some(c), _) if c.is_whitespace() => self.bump(),
                (Some('/'), Some('/')) => {
                    while self.peek_char(0).is_some_and(|c| c != '\n') {
                        self.bump();
                    }
                }
                (Some('('), Some('*')) | (Some('/'), Some('*')) => {
                    let (l, c) = (self.line, self.col);
                    let close = if self.peek_char(0) == Some('(') {
                        ')'
                    } else {
                        '/'
                    };
                    self.bump();
                    self.bump();
                    loop {
                        match (self.peek_char(0), self.peek_char(1)) {
                            (Some('*'), Some(x)) if x == close => {
                                self.bump();
                                self.bump();
                                break;
                            }
                            (Some(_), _) => self.bump(),
                            (None, _) => return Err(fcl_err(l, c, "unterminated comment")),
                        }
                    }
                }
                _ => return Ok(()),
            }
        }
    }
    fn next(&mut self) -> Result<Token> {
        self.skip_space()?;
        let (line, col) = (self.line, self.col);
        let t = |tok| Ok(Token { tok, line, col });
        let Some(c) = self.peek_char(0) else {
            return t(Tok::Eof);
        };
        let starts_number = c.is_ascii_digit()
            || ((c == '-' || c == '+' || c == '.')
                && self
                    .peek_char(1)
                    .is_some_and(|d| d.is_ascii_digit() || (c != '.' && d == '.')))
            || ((c == '-' || c == '+') && self.peek_char(1).is_some_and(|d| d == 'i' || d == 'n'));
        if starts_number {
            let start = self.pos;
            self.bump();
            loop {
                match (self.peek_char(0), self.peek_char(1)) {
                    (Some('.'), Some('.')) => break,
                    (Some(d), _) if d.is_ascii_alphanumeric() || d == '.' => self.bump(),
                    (Some('-' | '+'), _)
                        if matches!(self.text[..self.pos].chars().next_back(), Some('e' | 'E')) =>
                    {
                        self.bump()
                    }
                    _ => break,
                }
            }
            let s = &self.text[start..self.pos];
            return match parse_number(s) {
                Some(v) => t(Tok::Num(v)),
                None => Err(fcl_err(line, col, format!("bad number `{s}`"))),
            };
        }
        if c.is_alphabetic() || c == '_' {
            let start = self.pos;
            while self
                .peek_char(0)
                .is_some_and(|d| d.is_alphanumeric() || d == '_')
            {
                self.bump();
            }
            return t(Tok::Ident(self.text[start..self.pos].to_string()));
        }
        let rest = &self.text[self.pos..];
        for s in [":=", ".."] {
            if rest.starts_with(s) {
                self.bump();
                self.bump();
                return t(Tok::Sym(s));
            }
        }
        for s in [":", ";", "(", ")", ",", "|"] {
            if rest.starts_with(s) {
                self.bump();
                return t(Tok::Sym(s));
            }
        }
        Err(fcl_err(line, col, format!("unexpected character `{c}`")))
    }
    /// Raw text to the end of the line or a `;` (consumed), without `//` comments.
    /// A slice of the text: the caller copies what it keeps, once.
    fn raw_line(&mut self) -> (&'a str, usize, usize) {
        while self.peek_char(0).is_some_and(|c| c == ' ' || c == '\t') {
            self.bump();
        }
        let (line, col) = (self.line, self.col);
        let start = self.pos;
        while let Some(c) = self.peek_char(0) {
            if c == '\n' || c == ';' || (c == '/' && self.peek_char(1) == Some('/')) {
                break;
            }
            self.bump();
        }
        let text = self.text[start..self.pos].trim_end();
        if self.peek_char(0) == Some(';') {
            self.bump();
        }
        (text, line, col)
    }
}

fn parse_number(s: &str) -> Option<f64> {
    let lower = s.to_ascii_lowercase();
    match lower.as_str() {
        "nan" | "+nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => lower.parse().ok(),
    }
}

struct Parser<'a> {
    lex: Lexer<'a>,
    look: Token,
}

struct RawRule {
    text: String,
    line: usize,
    col: usize,
}

struct RawBlock {
    block: RuleBlock,
    accu: Option<SNorm>,
    rules: Vec<RawRule>,
}

struct RawVar {
    name: String,
    line: usize,
    col: usize,
    range: Option<(f64, f64)>,
    terms: Vec<Term>,
    method: Option<Defuzzifier>,
    accu: Option<SNorm>,
    default: Option<NoFire>,
    defined: bool,
}

impl RawVar {
    fn new(name: String, line: usize, col: usize) -> Self {
        RawVar {
            name,
            line,
            col,
            range: None,
            terms: Vec::new(),
            method: None,
            accu: None,
            default: None,
            defined: false,
        }
    }
    fn range_or_guess(&self) -> Result<(f64, f64)> {
        if let Some(r) = self.range {
            return Ok(r);
        }
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        for t in &self.terms {
            let xs: Vec<f64> = match t.shape() {
                Shape::Points(p) => p.iter().map(|q| q.0).collect(),
                Shape::Linear(_) | Shape::Function(_) => Vec::new(),
                s => s.parameters(),
            };
            for x in xs {
                lo = lo.min(x);
                hi = hi.max(x);
            }
        }
        if lo < hi {
            Ok((lo, hi))
        } else {
            Err(fcl_err(
                self.line,
                self.col,
                format!("variable `{}` needs a RANGE", self.name),
            ))
        }
    }
}

fn is_kw(t: &Tok, k: &str) -> bool {
    matches!(t, Tok::Ident(w) if w.eq_ignore_ascii_case(k))
}

fn show(t: &Tok) -> String {
    match t {
        Tok::Ident(s) => format!("`{s}`"),
        Tok::Num(x) => format!("`{x}`"),
        Tok::Sym(s) => format!("`{s}`"),
        Tok::Eof => "the end of the file".into(),
    }
}

impl Parser<'_> {
    fn advance(&mut self) -> Result<Token> {
        let next = self.lex.next()?;
        Ok(core::mem::replace(&mut self.look, next))
    }
    fn err_here(&self, msg: impl Into<String>) -> Error {
        fcl_err(self.look.line, self.look.col, msg)
    }
    fn expect_sym(&mut self, s: &str) -> Result<()> {
        if self.look.tok
            == Tok::Sym(match s {
                ":=" => ":=",
                ":" => ":",
                ";" => ";",
                "(" => "(",
                ")" => ")",
                "," => ",",
                ".." => "..",
                _ => "|",
            })
        {
            self.advance()?;
            Ok(())
        } else {
            Err(self.err_here(format!("expected `{s}`, found {}", show(&self.look.tok))))
        }
    }
    fn expect_kw(&mut self, k: &str) -> Result<()> {
        if is_kw(&self.look.tok, k) {
            self.advance()?;
            Ok(())
        } else {
            Err(self.err_here(format!("expected `{k}`, found {}", show(&self.look.tok))))
        }
    }
    fn ident(&mut self, what: &str) -> Result<Token> {
        match self.look.tok {
            Tok::Ident(_) => self.advance(),
            _ => Err(self.err_here(format!("expected {what}, found {}", show(&self.look.tok)))),
        }
    }
    fn number(&mut self) -> Result<f64> {
        match self.look.tok {
            Tok::Num(v) => {
                self.advance()?;
                Ok(v)
            }
            Tok::Ident(ref s) if parse_number(s).is_some() => {
                let v = parse_number(s).unwrap_or(f64::NAN);
                self.advance()?;
                Ok(v)
            }
            _ => Err(self.err_here(format!("expected a number, found {}", show(&self.look.tok)))),
        }
    }
    fn is_number(&self) -> bool {
        matches!(self.look.tok, Tok::Num(_))
            || matches!(&self.look.tok, Tok::Ident(s) if matches!(s.to_ascii_lowercase().as_str(), "nan" | "inf"))
    }
    /// An optional name on the same line as the keyword just read.
    fn name_on_line(&mut self, kw_line: usize) -> Result<Option<String>> {
        if let Tok::Ident(s) = &self.look.tok
            && self.look.line == kw_line
        {
            let s = s.clone();
            self.advance()?;
            return Ok(Some(s));
        }
        Ok(None)
    }

    fn var_decls(&mut self, out: &mut Vec<RawVar>) -> Result<()> {
        while !is_kw(&self.look.tok, "END_VAR") {
            let t = self.ident("a variable name or `END_VAR`")?;
            let Tok::Ident(name) = t.tok else {
                unreachable!()
            };
            if out.iter().any(|v| v.name == name) {
                return Err(fcl_err(
                    t.line,
                    t.col,
                    format!("variable `{name}` declared twice"),
                ));
            }
            if out.len() >= MAX_VARIABLES {
                return Err(fcl_err(
                    t.line,
                    t.col,
                    format!("variable `{name}`: more than MAX_VARIABLES ({MAX_VARIABLES})"),
                ));
            }
            self.expect_sym(":")?;
            self.ident("a type such as `REAL`")?;
            // tolerate a RANGE in the declaration: `x : REAL; RANGE := (a .. b);` is handled in blocks
            self.expect_sym(";")?;
            out.push(RawVar::new(name, t.line, t.col));
        }
        self.advance()?;
        Ok(())
    }

    fn range(&mut self) -> Result<(f64, f64)> {
        let (l, c) = (self.look.line, self.look.col);
        self.expect_sym(":=")?;
        self.expect_sym("(")?;
        let a = self.number()?;
        self.expect_sym("..")?;
        let b = self.number()?;
        self.expect_sym(")")?;
        self.expect_sym(";")?;
        if !((b - a).is_finite() && a < b) {
            return Err(fcl_err(
                l,
                c,
                format!(
                    "RANGE needs finite min < max and a finite width max - min, got ({a} .. {b})"
                ),
            ));
        }
        Ok((a, b))
    }

    fn term(&mut self) -> Result<Term> {
        let t = self.ident("a term name")?;
        let Tok::Ident(name) = t.tok else {
            unreachable!()
        };
        self.expect_sym(":=")?;
        let (sl, sc) = (self.look.line, self.look.col);
        let located = |e: Error| match e {
            Error::InvalidShape { shape, reason } => {
                fcl_err(sl, sc, format!("term `{name}`: invalid {shape}: {reason}"))
            }
            Error::InvalidVariable { reason, .. } => {
                fcl_err(t.line, t.col, format!("term `{name}`: {reason}"))
            }
            Error::Expression {
                column, message, ..
            } => fcl_err(sl, sc + column, format!("term `{name}`: {message}")),
            other => other,
        };
        let shape_height: (Shape, f64) = if self.look.tok == Tok::Sym("(") {
            let mut pts = Vec::new();
            while self.look.tok == Tok::Sym("(") {
                self.advance()?;
                let x = self.number()?;
                self.expect_sym(",")?;
                let y = self.number()?;
                self.expect_sym(")")?;
                pts.push((x, y));
            }
            (Shape::Points(pts), 1.0)
        } else if self.is_number() {
            (Shape::Constant(self.number()?), 1.0)
        } else if is_kw(&self.look.tok, "Function") {
            // The rest of the line up to `;` is the expression; the lexer
            // stands just after the keyword.
            let (text, l, c) = self.lex.raw_line();
            self.look = self.lex.next()?;
            let e = Expression::parse(text).map_err(|e| match e {
                Error::Expression {
                    column, message, ..
                } => fcl_err(l, c + column - 1, format!("term `{name}`: {message}")),
                other => other,
            })?;
            return Term::new(name.clone(), Shape::Function(e)).map_err(located);
        } else {
            let st = self.ident("a membership function")?;
            let Tok::Ident(shape) = st.tok else {
                unreachable!()
            };
            let mut params = Vec::new();
            while self.is_number() {
                params.push(self.number()?);
            }
            if shape.eq_ignore_ascii_case("Discrete") {
                if params.len() % 2 != 0 {
                    return Err(fcl_err(
                        sl,
                        sc,
                        format!("term `{name}`: Discrete needs pairs x y"),
                    ));
                }
                (
                    Shape::Points(params.chunks(2).map(|p| (p[0], p[1])).collect()),
                    1.0,
                )
            } else {
                Shape::from_name(&shape, &params).map_err(|e| match e {
                    Error::InvalidShape { shape: "?", reason } => fcl_err(st.line, st.col, reason),
                    e => located(e),
                })?
            }
        };
        self.expect_sym(";")?;
        Term::with_height(name.clone(), shape_height.0, shape_height.1).map_err(located)
    }

    fn fuzzify(&mut self, v: &mut RawVar) -> Result<()> {
        loop {
            let t = self.look.clone();
            if is_kw(&t.tok, "END_FUZZIFY") {
                self.advance()?;
                return Ok(());
            } else if is_kw(&t.tok, "RANGE") {
                self.advance()?;
                v.range = Some(self.range()?);
            } else if is_kw(&t.tok, "TERM") {
                self.advance()?;
                let (l, c) = (self.look.line, self.look.col);
                if v.terms.len() >= MAX_TERMS {
                    return Err(fcl_err(
                        l,
                        c,
                        format!("`{}`: more than MAX_TERMS ({MAX_TERMS}) terms", v.name),
                    ));
                }
                let term = self.term()?;
                if v.terms.iter().any(|x| x.name() == term.name()) {
                    return Err(fcl_err(
                        l,
                        c,
                        format!("term `{}` defined twice", term.name()),
                    ));
                }
                v.terms.push(term);
            } else {
                return Err(self.err_here(format!(
                    "expected `TERM`, `RANGE` or `END_FUZZIFY`, found {}",
                    show(&t.tok)
                )));
            }
        }
    }

    fn defuzzify(&mut self, v: &mut RawVar) -> Result<()> {
        loop {
            let t = self.look.clone();
            if is_kw(&t.tok, "END_DEFUZZIFY") {
                self.advance()?;
                return Ok(());
            } else if is_kw(&t.tok, "RANGE") {
                self.advance()?;
                v.range = Some(self.range()?);
            } else if is_kw(&t.tok, "TERM") {
                self.advance()?;
                let (l, c) = (self.look.line, self.look.col);
                if v.terms.len() >= MAX_TERMS {
                    return Err(fcl_err(
                        l,
                        c,
                        format!("`{}`: more than MAX_TERMS ({MAX_TERMS}) terms", v.name),
                    ));
                }
                let term = self.term()?;
                if v.terms.iter().any(|x| x.name() == term.name()) {
                    return Err(fcl_err(
                        l,
                        c,
                        format!("term `{}` defined twice", term.name()),
                    ));
                }
                v.terms.push(term);
            } else if is_kw(&t.tok, "METHOD") {
                self.advance()?;
                self.expect_sym(":")?;
                let m = self.ident("a defuzzification method")?;
                let Tok::Ident(s) = &m.tok else {
                    unreachable!()
                };
                v.method = Some(
                    Defuzzifier::from_name(s)
                        .ok_or_else(|| fcl_err(m.line, m.col, format!("unknown METHOD `{s}`")))?,
                );
                self.expect_sym(";")?;
            } else if is_kw(&t.tok, "ACCU") {
                self.advance()?;
                v.accu = Some(self.snorm("ACCU")?);
            } else if is_kw(&t.tok, "DEFAULT") {
                self.advance()?;
                self.expect_sym(":=")?;
                let (l, c) = (self.look.line, self.look.col);
                let value = self.number()?;
                if value.is_infinite() {
                    return Err(fcl_err(
                        l,
                        c,
                        format!("DEFAULT {value} is infinite: a finite number or nan"),
                    ));
                }
                let mut policy = NoFire::Default(value);
                if self.look.tok == Tok::Sym("|") {
                    self.advance()?;
                    self.expect_kw("NC")?;
                    policy = NoFire::HoldPrevious(value);
                } else if is_kw(&self.look.tok, "NC") {
                    self.advance()?;
                    policy = NoFire::HoldPrevious(value);
                }
                self.expect_sym(";")?;
                v.default = Some(policy);
            } else if is_kw(&t.tok, "LOCK") {
                return Err(self.err_here("`LOCK` is not supported"));
            } else {
                return Err(self.err_here(format!(
                    "expected `TERM`, `RANGE`, `METHOD`, `ACCU`, `DEFAULT` or `END_DEFUZZIFY`, found {}",
                    show(&t.tok)
                )));
            }
        }
    }

    fn snorm(&mut self, what: &str) -> Result<SNorm> {
        self.expect_sym(":")?;
        let m = self.ident("an operator")?;
        let Tok::Ident(s) = &m.tok else {
            unreachable!()
        };
        let r = SNorm::from_name(s)
            .ok_or_else(|| fcl_err(m.line, m.col, format!("unknown {what} operator `{s}`")))?;
        self.expect_sym(";")?;
        Ok(r)
    }

    fn tnorm(&mut self, what: &str) -> Result<TNorm> {
        self.expect_sym(":")?;
        let m = self.ident("an operator")?;
        let Tok::Ident(s) = &m.tok else {
            unreachable!()
        };
        let r = TNorm::from_name(s)
            .ok_or_else(|| fcl_err(m.line, m.col, format!("unknown {what} operator `{s}`")))?;
        self.expect_sym(";")?;
        Ok(r)
    }

    fn ruleblock(&mut self, name: Option<String>, rules_before: usize) -> Result<RawBlock> {
        let mut b = RawBlock {
            block: RuleBlock {
                name,
                ..RuleBlock::default()
            },
            accu: None,
            rules: Vec::new(),
        };
        loop {
            let t = self.look.clone();
            if is_kw(&t.tok, "END_RULEBLOCK") {
                self.advance()?;
                return Ok(b);
            } else if is_kw(&t.tok, "AND") {
                self.advance()?;
                b.block.conjunction = Some(self.tnorm("AND")?);
            } else if is_kw(&t.tok, "OR") {
                self.advance()?;
                b.block.disjunction = Some(self.snorm("OR")?);
            } else if is_kw(&t.tok, "ACT") {
                self.advance()?;
                b.block.implication = Some(self.tnorm("ACT")?);
            } else if is_kw(&t.tok, "ACCU") {
                self.advance()?;
                b.accu = Some(self.snorm("ACCU")?);
            } else if is_kw(&t.tok, "RULE") {
                // RULE label : text   (the lexer is one token ahead: the label)
                if rules_before + b.rules.len() >= MAX_RULES {
                    return Err(self.err_here(format!(
                        "rule {}: more than MAX_RULES ({MAX_RULES}) rules",
                        rules_before + b.rules.len() + 1
                    )));
                }
                self.advance()?;
                match self.look.tok {
                    Tok::Num(_) | Tok::Ident(_) => {}
                    _ => {
                        return Err(self.err_here(format!(
                            "expected a rule label, found {}",
                            show(&self.look.tok)
                        )));
                    }
                }
                // the lexer now sits just after the label; the next token must be `:`
                self.lex.skip_space()?;
                if self.lex.peek_char(0) != Some(':') || self.lex.peek_char(1) == Some('=') {
                    let (l, c) = (self.lex.line, self.lex.col);
                    return Err(fcl_err(l, c, "expected `:` after the rule label"));
                }
                self.lex.bump();
                let (text, line, col) = self.lex.raw_line();
                b.rules.push(RawRule {
                    text: text.to_string(),
                    line,
                    col,
                });
                self.look = self.lex.next()?;
            } else {
                return Err(self.err_here(format!(
                    "expected `RULE`, `AND`, `OR`, `ACT`, `ACCU` or `END_RULEBLOCK`, found {}",
                    show(&t.tok)
                )));
            }
        }
    }
}

/// The text of an FCL file, read only when it is within
/// [`MAX_FCL_BYTES`]: the file's length is checked first, and the read
/// stops one byte past the limit, so that a pipe or a device is bounded too.
///
/// # Errors
/// [`Error::TooLarge`] naming the file, its size and the limit;
/// [`Error::Read`] naming the file when it cannot be opened or read, or is
/// not UTF-8.
pub fn read_file(path: impl AsRef<std::path::Path>) -> Result<String> {
    use std::io::Read as _;
    let path = path.as_ref();
    let file = path.display().to_string();
    let read_error = |e: std::io::Error| Error::Read {
        file: file.clone(),
        message: e.to_string(),
    };
    let handle = std::fs::File::open(path).map_err(read_error)?;
    let len = handle.metadata().map_err(read_error)?.len();
    if len > MAX_FCL_BYTES {
        return Err(Error::TooLarge {
            file,
            size: Some(len),
            limit: MAX_FCL_BYTES,
        });
    }
    // A regular file's length sizes the buffer; a stream's is 0.
    let mut bytes = Vec::with_capacity(usize::try_from(len).unwrap_or(0));
    handle
        .take(MAX_FCL_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > MAX_FCL_BYTES {
        return Err(Error::TooLarge {
            file,
            size: None,
            limit: MAX_FCL_BYTES,
        });
    }
    String::from_utf8(bytes).map_err(|e| Error::Read {
        file: file.clone(),
        message: format!("not UTF-8 text: {e}"),
    })
}

/// Reads a system from an FCL file: [`read_file`], then [`load`].
///
/// # Errors
/// As [`read_file`]; [`load`]'s errors (with their line and column) as they
/// are, for the caller to put the file's name to.
pub fn load_file(path: impl AsRef<std::path::Path>) -> Result<System> {
    load(&read_file(path)?)
}

/// Reads a system from FCL text.
///
/// # Errors
/// [`Error::Fcl`] with the line and column of the problem (rule errors
/// included: their column is translated to the file's).
pub fn load(text: &str) -> Result<System> {
    let mut lex = Lexer {
        text,
        pos: 0,
        line: 1,
        col: 1,
    };
    let first = lex.next()?;
    let mut p = Parser { lex, look: first };
    let fb = p.look.line;
    p.expect_kw("FUNCTION_BLOCK")?;
    let name = p.name_on_line(fb)?.unwrap_or_default();
    let mut inputs: Vec<RawVar> = Vec::new();
    let mut outputs: Vec<RawVar> = Vec::new();
    let mut blocks: Vec<RawBlock> = Vec::new();
    loop {
        let t = p.look.clone();
        if is_kw(&t.tok, "END_FUNCTION_BLOCK") {
            p.advance()?;
            break;
        } else if is_kw(&t.tok, "VAR_INPUT") {
            p.advance()?;
            p.var_decls(&mut inputs)?;
        } else if is_kw(&t.tok, "VAR_OUTPUT") {
            p.advance()?;
            p.var_decls(&mut outputs)?;
        } else if is_kw(&t.tok, "FUZZIFY") || is_kw(&t.tok, "DEFUZZIFY") {
            let fuzz = is_kw(&t.tok, "FUZZIFY");
            p.advance()?;
            let n = p.ident("a variable name")?;
            let Tok::Ident(vn) = n.tok else {
                unreachable!()
            };
            let list = if fuzz { &mut inputs } else { &mut outputs };
            let Some(v) = list.iter_mut().find(|v| v.name == vn) else {
                let kind = if fuzz { "VAR_INPUT" } else { "VAR_OUTPUT" };
                return Err(fcl_err(
                    n.line,
                    n.col,
                    format!("`{vn}` is not declared in {kind}"),
                ));
            };
            if v.defined {
                return Err(fcl_err(n.line, n.col, format!("`{vn}` defined twice")));
            }
            v.defined = true;
            if fuzz {
                p.fuzzify(v)?;
            } else {
                p.defuzzify(v)?;
            }
        } else if is_kw(&t.tok, "RULEBLOCK") {
            p.advance()?;
            let name = p.name_on_line(t.line)?;
            let before = blocks.iter().map(|b| b.rules.len()).sum();
            blocks.push(p.ruleblock(name, before)?);
        } else {
            return Err(p.err_here(format!(
                "expected `VAR_INPUT`, `VAR_OUTPUT`, `FUZZIFY`, `DEFUZZIFY`, `RULEBLOCK` or `END_FUNCTION_BLOCK`, found {}",
                show(&t.tok)
            )));
        }
    }
    if p.look.tok != Tok::Eof {
        return Err(p.err_here(format!(
            "unexpected {} after END_FUNCTION_BLOCK",
            show(&p.look.tok)
        )));
    }
    // Build the variables.
    let mut sys = System::new(name);
    let located = |v: &RawVar, e: Error| match e {
        Error::InvalidVariable { variable, reason } => {
            fcl_err(v.line, v.col, format!("`{variable}`: {reason}"))
        }
        other => fcl_err(v.line, v.col, other.to_string()),
    };
    for v in &inputs {
        let (lo, hi) = v.range_or_guess()?;
        let mut iv = InputVariable::new(v.name.clone(), lo, hi).map_err(|e| located(v, e))?;
        for t in &v.terms {
            iv.add_term(t.clone()).map_err(|e| located(v, e))?;
        }
        sys.add_input(iv).map_err(|e| located(v, e))?;
    }
    for v in &outputs {
        let (lo, hi) = v.range_or_guess()?;
        let all_ts = !v.terms.is_empty() && v.terms.iter().all(|t| t.shape().is_takagi_sugeno());
        let method = v.method.unwrap_or(if all_ts {
            Defuzzifier::WeightedAverage
        } else {
            Defuzzifier::Centroid
        });
        let mut ov = OutputVariable::new(v.name.clone(), lo, hi)
            .map_err(|e| located(v, e))?
            .with_defuzzifier(method)
            .with_aggregation(v.accu)
            .with_no_fire(v.default.unwrap_or(NoFire::Error));
        for t in &v.terms {
            ov.add_term(t.clone()).map_err(|e| located(v, e))?;
        }
        sys.add_output(ov).map_err(|e| located(v, e))?;
    }
    // Rules, now that every variable is known.
    let mut number = 0;
    let mut accus = Vec::new();
    for raw in blocks {
        let mut block = raw.block;
        let mut concluded = Vec::new();
        for r in &raw.rules {
            number += 1;
            let scope = Scope {
                inputs: sys.inputs(),
                outputs: sys.outputs(),
            };
            let rule: Rule = parse_at(&r.text, scope)
                .map_err(|(c, m)| fcl_err(r.line, r.col + c - 1, format!("rule {number}: {m}")))?;
            for c in &rule.conclusions {
                concluded.push(c.variable.clone());
            }
            block.rules.push(rule);
        }
        if let Some(a) = raw.accu {
            accus.push((a, concluded));
        }
        sys.add_rule_block(block);
    }
    for (a, names) in accus {
        for o in sys.outputs_mut() {
            if o.aggregation().is_none() && names.iter().any(|n| n == o.name()) {
                o.set_aggregation(Some(a));
            }
        }
    }
    Ok(sys)
}

fn num(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x == f64::INFINITY {
        "inf".into()
    } else if x == f64::NEG_INFINITY {
        "-inf".into()
    } else {
        format!("{x}")
    }
}

fn term_text(t: &Term) -> String {
    match t.shape() {
        Shape::Points(p) => p
            .iter()
            .map(|(x, y)| format!("({}, {})", num(*x), num(*y)))
            .collect::<Vec<_>>()
            .join(" "),
        Shape::Constant(c) => num(*c),
        Shape::Function(e) => format!("Function {}", e.text()),
        s => {
            let mut out = s.name().to_string();
            for p in s.parameters() {
                out.push(' ');
                out.push_str(&num(p));
            }
            if t.height() != 1.0 {
                out.push(' ');
                out.push_str(&num(t.height()));
            }
            out
        }
    }
}

/// Writes a system as FCL (fuzzylite's dialect of IEC 61131-7: `ACCU` in
/// `DEFUZZIFY`, terms as class names or points, rules ending in `;`).
pub fn write(sys: &System) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "FUNCTION_BLOCK {}\n", sys.name());
    let _ = writeln!(s, "VAR_INPUT");
    for v in sys.inputs() {
        let _ = writeln!(s, "  {} : REAL;", v.name());
    }
    let _ = writeln!(s, "END_VAR\n\nVAR_OUTPUT");
    for v in sys.outputs() {
        let _ = writeln!(s, "  {} : REAL;", v.name());
    }
    let _ = writeln!(s, "END_VAR\n");
    for v in sys.inputs() {
        let _ = writeln!(s, "FUZZIFY {}", v.name());
        let _ = writeln!(
            s,
            "  RANGE := ({} .. {});",
            num(v.range().0),
            num(v.range().1)
        );
        for t in v.terms() {
            let _ = writeln!(s, "  TERM {} := {};", t.name(), term_text(t));
        }
        let _ = writeln!(s, "END_FUZZIFY\n");
    }
    for v in sys.outputs() {
        let _ = writeln!(s, "DEFUZZIFY {}", v.name());
        let _ = writeln!(
            s,
            "  RANGE := ({} .. {});",
            num(v.range().0),
            num(v.range().1)
        );
        for t in v.terms() {
            let _ = writeln!(s, "  TERM {} := {};", t.name(), term_text(t));
        }
        let _ = writeln!(s, "  METHOD : {};", v.defuzzifier().fcl_name());
        if let Some(a) = v.aggregation() {
            let _ = writeln!(s, "  ACCU : {};", a.fcl_name());
        }
        match v.no_fire() {
            NoFire::Default(x) => {
                let _ = writeln!(s, "  DEFAULT := {};", num(x));
            }
            NoFire::HoldPrevious(x) => {
                let _ = writeln!(s, "  DEFAULT := {} | NC;", num(x));
            }
            NoFire::Error => {}
        }
        let _ = writeln!(s, "END_DEFUZZIFY\n");
    }
    let mut n = 0;
    for b in sys.rule_blocks() {
        let _ = writeln!(s, "RULEBLOCK {}", b.name.as_deref().unwrap_or(""));
        if let Some(t) = b.conjunction {
            let _ = writeln!(s, "  AND : {};", t.fcl_name());
        }
        if let Some(t) = b.disjunction {
            let _ = writeln!(s, "  OR : {};", t.fcl_name());
        }
        if let Some(t) = b.implication {
            let _ = writeln!(s, "  ACT : {};", t.fcl_name());
        }
        for r in &b.rules {
            n += 1;
            let _ = writeln!(s, "  RULE {n} : {r};");
        }
        let _ = writeln!(s, "END_RULEBLOCK\n");
    }
    s.push_str("END_FUNCTION_BLOCK\n");
    s
}
