//! Rules as text: `IF distance IS near AND rate IS NOT negative THEN q IS small AND r IS big WITH 0.5`.
//!
//! Grammar (keywords case-insensitive; AND binds tighter than OR):
//!
//! ```text
//! rule        := ["RULE" label ":"] "IF" or "THEN" conclusion (("AND" | ",") conclusion)* ["WITH" weight] [";"]
//! or          := and ("OR" and)*
//! and         := unary ("AND" unary)*
//! unary       := "NOT" unary | "(" or ")" | variable "IS" hedge* term | variable "IS" hedge* "any"
//! conclusion  := output "IS" hedge* term
//! hedge       := "not" | "very" | "somewhat" | "extremely" | "seldom"
//! ```
//!
//! An antecedent may name an output variable (chained systems): its degree
//! is the aggregated activation of that term by the rules evaluated before.

use crate::error::{Error, Result};
use crate::limits::{MAX_RULE_BYTES, MAX_RULE_DEPTH};
use crate::norm::Hedge;
use crate::variable::{InputVariable, OutputVariable};

/// The condition of a rule.
#[derive(Debug, Clone, PartialEq)]
pub enum Antecedent {
    /// `variable IS hedges... term`; `term` is `None` for `IS any`.
    Is {
        /// An input or output variable's name.
        variable: String,
        /// Hedges, in the order written (applied right to left).
        hedges: Vec<Hedge>,
        /// The term's name; `None` after the hedge `any`.
        term: Option<String>,
    },
    /// Both (the rule block's t-norm).
    And(Box<Antecedent>, Box<Antecedent>),
    /// Either (the rule block's s-norm).
    Or(Box<Antecedent>, Box<Antecedent>),
    /// The complement `1 - x`.
    Not(Box<Antecedent>),
}

/// One part of a rule's consequent: `output IS hedges... term`.
#[derive(Debug, Clone, PartialEq)]
pub struct Conclusion {
    /// The output variable's name.
    pub variable: String,
    /// Hedges applied to the rule's degree for this conclusion.
    pub hedges: Vec<Hedge>,
    /// The term's name.
    pub term: String,
}

/// A parsed rule. Names are checked against the system's variables when parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct Rule {
    /// The condition.
    pub antecedent: Antecedent,
    /// The conclusions.
    pub conclusions: Vec<Conclusion>,
    /// The weight in `[0, 1]` (`WITH w`; 1 if absent).
    pub weight: f64,
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Word(String),
    Num(f64),
    Sym(char),
}

fn tokenize(text: &str) -> core::result::Result<Vec<(Tok, usize)>, (usize, String)> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_alphabetic() || c == '_' {
            let s = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push((Tok::Word(chars[s..i].iter().collect()), col));
        } else if c.is_ascii_digit() || c == '.' || c == '-' || c == '+' {
            let s = i;
            i += 1;
            while i < chars.len()
                && (chars[i].is_ascii_digit()
                    || chars[i] == '.'
                    || chars[i] == 'e'
                    || chars[i] == 'E'
                    || ((chars[i] == '-' || chars[i] == '+') && matches!(chars[i - 1], 'e' | 'E')))
            {
                i += 1;
            }
            let s: String = chars[s..i].iter().collect();
            let v: f64 = s.parse().map_err(|_| (col, format!("bad number `{s}`")))?;
            out.push((Tok::Num(v), col));
        } else if "(),;:".contains(c) {
            out.push((Tok::Sym(c), col));
            i += 1;
        } else {
            return Err((col, format!("unexpected character `{c}`")));
        }
    }
    Ok(out)
}

/// The variables a rule may name.
#[derive(Clone, Copy)]
pub(crate) struct Scope<'a> {
    pub inputs: &'a [InputVariable],
    pub outputs: &'a [OutputVariable],
}

impl<'a> Scope<'a> {
    fn term_names(self, var: &str) -> Option<Vec<&'a str>> {
        if let Some(v) = self.inputs.iter().find(|v| v.name() == var) {
            return Some(v.terms().iter().map(|t| t.name()).collect());
        }
        self.outputs
            .iter()
            .find(|v| v.name() == var)
            .map(|v| v.terms().iter().map(|t| t.name()).collect())
    }
}

struct Parser<'a> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    end_col: usize,
    scope: Scope<'a>,
    /// Parentheses and `NOT`s open at the current position.
    open: usize,
}

type PResult<T> = core::result::Result<T, (usize, String)>;

fn kw(t: &Tok, k: &str) -> bool {
    matches!(t, Tok::Word(w) if w.eq_ignore_ascii_case(k))
}

fn show(t: &Tok) -> String {
    match t {
        Tok::Word(w) => format!("`{w}`"),
        Tok::Num(x) => format!("`{x}`"),
        Tok::Sym(c) => format!("`{c}`"),
    }
}

impl Parser<'_> {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos).map(|t| &t.0)
    }
    fn col(&self) -> usize {
        self.toks.get(self.pos).map_or(self.end_col, |t| t.1)
    }
    fn found(&self) -> String {
        self.peek().map_or("the end of the rule".into(), show)
    }
    fn is_kw(&self, k: &str) -> bool {
        self.peek().is_some_and(|t| kw(t, k))
    }
    fn expect_kw(&mut self, k: &str) -> PResult<()> {
        if self.is_kw(k) {
            self.pos += 1;
            Ok(())
        } else {
            Err((
                self.col(),
                format!("expected `{k}`, found {}", self.found()),
            ))
        }
    }
    fn word(&mut self, what: &str) -> PResult<(String, usize)> {
        match self.toks.get(self.pos) {
            Some((Tok::Word(w), c)) => {
                let r = (w.clone(), *c);
                self.pos += 1;
                Ok(r)
            }
            _ => Err((
                self.col(),
                format!("expected {what}, found {}", self.found()),
            )),
        }
    }

    fn rule(&mut self) -> PResult<Rule> {
        // optional "RULE label :"
        if self.is_kw("RULE") {
            self.pos += 1;
            if !matches!(self.peek(), Some(Tok::Num(_) | Tok::Word(_))) {
                return Err((
                    self.col(),
                    format!("expected a rule label, found {}", self.found()),
                ));
            }
            self.pos += 1;
            if self.peek() != Some(&Tok::Sym(':')) {
                return Err((self.col(), format!("expected `:`, found {}", self.found())));
            }
            self.pos += 1;
        }
        self.expect_kw("IF")?;
        let (antecedent, _) = self.or()?;
        self.expect_kw("THEN")?;
        let mut conclusions = vec![self.conclusion()?];
        while self.is_kw("AND") || self.peek() == Some(&Tok::Sym(',')) {
            self.pos += 1;
            conclusions.push(self.conclusion()?);
        }
        let mut weight = 1.0;
        if self.is_kw("WITH") {
            self.pos += 1;
            let c = self.col();
            match self.peek() {
                Some(Tok::Num(w)) if (0.0..=1.0).contains(w) => {
                    weight = *w;
                    self.pos += 1;
                }
                Some(Tok::Num(w)) => return Err((c, format!("weight {w} is not within [0, 1]"))),
                _ => return Err((c, format!("expected a weight, found {}", self.found()))),
            }
        }
        if self.peek() == Some(&Tok::Sym(';')) {
            self.pos += 1;
        }
        if self.pos < self.toks.len() {
            return Err((
                self.col(),
                format!("unexpected {} after the rule", self.found()),
            ));
        }
        Ok(Rule {
            antecedent,
            conclusions,
            weight,
        })
    }

    /// Refuses a parenthesis or `NOT` at `col` that would nest deeper than the limit.
    fn open_level(&mut self, col: usize) -> PResult<()> {
        // A printed condition opens up to a parenthesis and a NOT per level of its tree.
        self.open += 1;
        if self.open > 2 * MAX_RULE_DEPTH {
            return Err((
                col,
                format!(
                    "the condition nests deeper than {} parentheses and NOTs (2 x MAX_RULE_DEPTH, {MAX_RULE_DEPTH})",
                    2 * MAX_RULE_DEPTH
                ),
            ));
        }
        Ok(())
    }

    /// The depth of a node over children of the given depths, refused past the limit.
    fn node_depth(col: usize, children: usize) -> PResult<usize> {
        let depth = children + 1;
        if depth > MAX_RULE_DEPTH {
            return Err((
                col,
                format!(
                    "the condition nests deeper than {MAX_RULE_DEPTH} levels (MAX_RULE_DEPTH; each AND / OR \
                     of a chain is one level)"
                ),
            ));
        }
        Ok(depth)
    }

    fn or(&mut self) -> PResult<(Antecedent, usize)> {
        let (mut left, mut depth) = self.and()?;
        while self.is_kw("OR") {
            let col = self.col();
            self.pos += 1;
            let (right, d) = self.and()?;
            depth = Self::node_depth(col, depth.max(d))?;
            left = Antecedent::Or(Box::new(left), Box::new(right));
        }
        Ok((left, depth))
    }

    fn and(&mut self) -> PResult<(Antecedent, usize)> {
        let (mut left, mut depth) = self.unary()?;
        while self.is_kw("AND") {
            let col = self.col();
            self.pos += 1;
            let (right, d) = self.unary()?;
            depth = Self::node_depth(col, depth.max(d))?;
            left = Antecedent::And(Box::new(left), Box::new(right));
        }
        Ok((left, depth))
    }

    fn unary(&mut self) -> PResult<(Antecedent, usize)> {
        if self.is_kw("NOT") {
            let col = self.col();
            self.open_level(col)?;
            self.pos += 1;
            let (inner, d) = self.unary()?;
            self.open -= 1;
            return Ok((Antecedent::Not(Box::new(inner)), Self::node_depth(col, d)?));
        }
        if self.peek() == Some(&Tok::Sym('(')) {
            let col = self.col();
            self.open_level(col)?;
            self.pos += 1;
            let inner = self.or()?;
            if self.peek() != Some(&Tok::Sym(')')) {
                return Err((self.col(), format!("expected `)`, found {}", self.found())));
            }
            self.pos += 1;
            self.open -= 1;
            return Ok(inner);
        }
        let (variable, col) = self.word("a variable")?;
        let terms = self
            .scope
            .term_names(&variable)
            .ok_or((col, format!("unknown variable `{variable}`")))?;
        self.expect_kw("IS")?;
        let (hedges, term) = self.hedges_and_term(&variable, &terms, true)?;
        Ok((
            Antecedent::Is {
                variable,
                hedges,
                term,
            },
            1,
        ))
    }

    fn hedges_and_term(
        &mut self,
        variable: &str,
        terms: &[&str],
        allow_any: bool,
    ) -> PResult<(Vec<Hedge>, Option<String>)> {
        let mut hedges = Vec::new();
        loop {
            let (w, c) = self.word("a term or hedge")?;
            let is_term = terms.contains(&w.as_str());
            let hedge = Hedge::from_name(&w);
            // A word that is both a hedge and a term is a term unless a term or hedge follows.
            let next_is_word = matches!(self.peek(), Some(Tok::Word(n))
                if terms.contains(&n.as_str()) || Hedge::from_name(n).is_some());
            if is_term && !(hedge.is_some() && next_is_word) {
                return Ok((hedges, Some(w)));
            }
            match hedge {
                Some(Hedge::Any) if allow_any => {
                    hedges.push(Hedge::Any);
                    return Ok((hedges, None));
                }
                Some(Hedge::Any) => return Err((c, "`any` cannot be concluded".into())),
                Some(h) => hedges.push(h),
                None => return Err((c, format!("unknown term `{w}` of variable `{variable}`"))),
            }
        }
    }

    fn conclusion(&mut self) -> PResult<Conclusion> {
        let (variable, col) = self.word("an output variable")?;
        let Some(out) = self.scope.outputs.iter().find(|v| v.name() == variable) else {
            let msg = if self.scope.inputs.iter().any(|v| v.name() == variable) {
                format!("`{variable}` is an input variable; a conclusion needs an output")
            } else {
                format!("unknown output variable `{variable}`")
            };
            return Err((col, msg));
        };
        let terms: Vec<&str> = out.terms().iter().map(|t| t.name()).collect();
        self.expect_kw("IS")?;
        let (hedges, term) = self.hedges_and_term(&variable, &terms, false)?;
        Ok(Conclusion {
            variable,
            hedges,
            term: term.unwrap_or_default(),
        })
    }
}

impl Rule {
    /// Parses a rule, checking variable and term names against the given
    /// variables. `number` is the rule's number reported in errors.
    ///
    /// # Errors
    /// [`Error::Rule`] with the column and the word that is wrong, also for
    /// a condition nested deeper than
    /// [`MAX_RULE_DEPTH`] allows, or a text longer than
    /// [`MAX_RULE_BYTES`].
    pub fn parse(
        text: &str,
        inputs: &[InputVariable],
        outputs: &[OutputVariable],
        number: usize,
    ) -> Result<Rule> {
        parse_at(text, Scope { inputs, outputs }).map_err(|(column, message)| Error::Rule {
            rule: number,
            column,
            message,
        })
    }
}

pub(crate) fn parse_at(text: &str, scope: Scope<'_>) -> PResult<Rule> {
    if text.len() > MAX_RULE_BYTES {
        return Err((
            1,
            format!(
                "the rule is {} bytes long, above the limit of {MAX_RULE_BYTES} (MAX_RULE_BYTES)",
                text.len()
            ),
        ));
    }
    let toks = tokenize(text)?;
    let mut p = Parser {
        toks,
        pos: 0,
        end_col: text.chars().count() + 1,
        scope,
        open: 0,
    };
    p.rule()
}

fn prec(a: &Antecedent) -> u8 {
    match a {
        Antecedent::Or(..) => 1,
        Antecedent::And(..) => 2,
        _ => 3,
    }
}

impl Antecedent {
    /// The depth of the condition's tree: 1 for `variable IS term`, one more
    /// for each `AND`, `OR` or `NOT` above it. Computed without recursion, so
    /// that a tree built in code deeper than [`MAX_RULE_DEPTH`] can be refused.
    pub fn depth(&self) -> usize {
        let mut deepest = 0;
        let mut stack = vec![(self, 1usize)];
        while let Some((a, d)) = stack.pop() {
            deepest = deepest.max(d);
            match a {
                Antecedent::Is { .. } => {}
                Antecedent::And(l, r) | Antecedent::Or(l, r) => {
                    stack.push((l, d + 1));
                    stack.push((r, d + 1));
                }
                Antecedent::Not(x) => stack.push((x, d + 1)),
            }
        }
        deepest
    }
}

/// A piece of a condition still to print.
enum Piece<'a> {
    Node(&'a Antecedent),
    Text(&'static str),
}

/// Prints without recursion (a condition of any depth prints).
impl core::fmt::Display for Antecedent {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        fn side<'a>(stack: &mut Vec<Piece<'a>>, a: &'a Antecedent, paren: bool) {
            if paren {
                stack.push(Piece::Text(")"));
                stack.push(Piece::Node(a));
                stack.push(Piece::Text("("));
            } else {
                stack.push(Piece::Node(a));
            }
        }
        let mut stack = vec![Piece::Node(self)];
        while let Some(piece) = stack.pop() {
            let node = match piece {
                Piece::Text(t) => {
                    f.write_str(t)?;
                    continue;
                }
                Piece::Node(a) => a,
            };
            match node {
                Antecedent::Is {
                    variable,
                    hedges,
                    term,
                } => {
                    write!(f, "{variable} IS")?;
                    for h in hedges {
                        write!(f, " {}", h.name())?;
                    }
                    if let Some(t) = term {
                        write!(f, " {t}")?;
                    }
                }
                Antecedent::And(l, r) | Antecedent::Or(l, r) => {
                    // pushed in reverse: left, operator, right
                    let p = prec(node);
                    side(&mut stack, r, prec(r) <= p);
                    stack.push(Piece::Text(if p == 2 { " AND " } else { " OR " }));
                    side(&mut stack, l, prec(l) < p);
                }
                Antecedent::Not(a) => {
                    side(
                        &mut stack,
                        a,
                        prec(a) < 3 || matches!(**a, Antecedent::Not(_)),
                    );
                    stack.push(Piece::Text("NOT "));
                }
            }
        }
        Ok(())
    }
}

impl core::fmt::Display for Rule {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "IF {} THEN ", self.antecedent)?;
        for (i, c) in self.conclusions.iter().enumerate() {
            if i > 0 {
                f.write_str(" AND ")?;
            }
            write!(f, "{} IS", c.variable)?;
            for h in &c.hedges {
                write!(f, " {}", h.name())?;
            }
            write!(f, " {}", c.term)?;
        }
        if self.weight != 1.0 {
            write!(f, " WITH {}", self.weight)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::term::{Shape, Term};

    fn vars() -> (Vec<InputVariable>, Vec<OutputVariable>) {
        let tri = || Shape::triangle(0.0, 0.5, 1.0).unwrap();
        let d = InputVariable::new("distance", 0.0, 1.0)
            .unwrap()
            .with_term(Term::new("near", tri()).unwrap())
            .unwrap()
            .with_term(Term::new("far", tri()).unwrap())
            .unwrap();
        let r = InputVariable::new("rate", 0.0, 1.0)
            .unwrap()
            .with_term(Term::new("negative", tri()).unwrap())
            .unwrap();
        let q = OutputVariable::new("q", 0.0, 1.0)
            .unwrap()
            .with_term(Term::new("small", tri()).unwrap())
            .unwrap()
            .with_term(Term::new("big", tri()).unwrap())
            .unwrap();
        (vec![d, r], vec![q])
    }

    #[test]
    fn parses_and_prints() {
        let (i, o) = vars();
        let r = Rule::parse(
            "IF distance IS near AND rate IS negative THEN q IS small AND q IS very big WITH 0.5",
            &i,
            &o,
            1,
        )
        .unwrap();
        assert_eq!(r.weight, 0.5);
        assert_eq!(r.conclusions.len(), 2);
        assert_eq!(r.conclusions[1].hedges, vec![Hedge::Very]);
        let text = r.to_string();
        assert_eq!(Rule::parse(&text, &i, &o, 1).unwrap(), r);

        let r = Rule::parse(
            "if not (distance is near or rate is not negative) and distance is any then q is big;",
            &i,
            &o,
            1,
        )
        .unwrap();
        let Antecedent::And(l, rt) = &r.antecedent else {
            panic!()
        };
        assert!(matches!(**l, Antecedent::Not(_)));
        assert!(matches!(&**rt, Antecedent::Is { term: None, .. }));
        assert_eq!(Rule::parse(&r.to_string(), &i, &o, 1).unwrap(), r);
        // precedence: a OR b AND c == a OR (b AND c)
        let r = Rule::parse(
            "IF distance IS near OR distance IS far AND rate IS negative THEN q IS big",
            &i,
            &o,
            1,
        )
        .unwrap();
        assert!(
            matches!(r.antecedent, Antecedent::Or(_, ref b) if matches!(**b, Antecedent::And(..)))
        );
        // right-nested AND prints with parentheses and survives a round trip
        let a = Rule::parse(
            "IF distance IS near AND (distance IS far AND rate IS negative) THEN q IS big",
            &i,
            &o,
            1,
        )
        .unwrap();
        assert_eq!(Rule::parse(&a.to_string(), &i, &o, 1).unwrap(), a);
    }

    #[test]
    fn errors_name_rule_column_and_word() {
        let (i, o) = vars();
        let e = Rule::parse("IF distance IS nearby THEN q IS small", &i, &o, 7).unwrap_err();
        let Error::Rule {
            rule,
            column,
            message,
        } = e
        else {
            panic!()
        };
        assert_eq!((rule, column), (7, 16));
        assert!(message.contains("`nearby`"), "{message}");
        let Error::Rule {
            column, message, ..
        } = Rule::parse("IF speed IS near THEN q IS small", &i, &o, 1).unwrap_err()
        else {
            panic!()
        };
        assert_eq!(column, 4);
        assert!(message.contains("`speed`"));
        let Error::Rule {
            column, message, ..
        } = Rule::parse("IF distance IS near q IS small", &i, &o, 1).unwrap_err()
        else {
            panic!()
        };
        assert_eq!(column, 21);
        assert!(message.contains("THEN"));
        let Error::Rule { column, .. } =
            Rule::parse("IF (distance IS near THEN q IS small", &i, &o, 1).unwrap_err()
        else {
            panic!()
        };
        assert_eq!(column, 22);
        assert!(Rule::parse("IF distance IS near THEN rate IS negative", &i, &o, 1).is_err());
        assert!(Rule::parse("IF distance IS near THEN q IS small WITH 2", &i, &o, 1).is_err());
        assert!(Rule::parse("IF distance IS near THEN q IS any", &i, &o, 1).is_err());
        assert!(Rule::parse("IF distance IS near THEN q IS small extra", &i, &o, 1).is_err());
        assert!(Rule::parse("IF distance IS near THEN", &i, &o, 1).is_err());
    }
}
