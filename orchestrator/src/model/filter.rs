//! `--where` expressions that select jobs by parameter, metric or state:
//! `f>1 and force_scale=1`, `state=failed or (re>=500 and not convection=cui)`.
//!
//! Grammar: `expr := and ('or' and)*`, `and := unary ('and' unary)*`,
//! `unary := 'not' unary | '(' expr ')' | NAME OP VALUE`, with `OP` one of
//! `= == != < <= > >=`, `VALUE` a number, a quoted string or a bare word; `&&`, `||` and
//! `!` are accepted for `and`, `or` and `not`. A name is looked up by the caller (a job's
//! parameter, metric or state); a job without it, or with a value of the other kind
//! (text against a number), does not match.

/// A field's value as the filter compares it.
#[derive(Clone, Debug, PartialEq)]
pub enum Field {
    /// A number (parameters, metrics).
    Num(f64),
    /// Text (state, sub-study, a string or boolean parameter).
    Text(String),
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Op {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

#[derive(Clone, Debug, PartialEq)]
enum Expr {
    Or(Vec<Expr>),
    And(Vec<Expr>),
    Not(Box<Expr>),
    Cmp { name: String, op: Op, value: Field },
}

/// A parsed `--where` expression.
#[derive(Clone, Debug, PartialEq)]
pub struct Filter {
    expr: Expr,
}

#[derive(Clone, Debug, PartialEq)]
enum Token {
    Word(String),
    Quoted(String),
    Op(Op),
    Open,
    Close,
    And,
    Or,
    Not,
}

fn tokens(text: &str) -> Result<Vec<Token>, String> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let next = chars.get(i + 1).copied();
        match c {
            ' ' | '\t' | '\n' => i += 1,
            '(' => {
                out.push(Token::Open);
                i += 1
            }
            ')' => {
                out.push(Token::Close);
                i += 1
            }
            '&' if next == Some('&') => {
                out.push(Token::And);
                i += 2
            }
            '|' if next == Some('|') => {
                out.push(Token::Or);
                i += 2
            }
            '!' if next == Some('=') => {
                out.push(Token::Op(Op::Ne));
                i += 2
            }
            '!' => {
                out.push(Token::Not);
                i += 1
            }
            '=' => {
                out.push(Token::Op(Op::Eq));
                i += if next == Some('=') { 2 } else { 1 }
            }
            '<' | '>' => {
                let eq = next == Some('=');
                out.push(Token::Op(match (c, eq) {
                    ('<', false) => Op::Lt,
                    ('<', true) => Op::Le,
                    ('>', false) => Op::Gt,
                    _ => Op::Ge,
                }));
                i += if eq { 2 } else { 1 }
            }
            '\'' | '"' => {
                let end = chars[i + 1..]
                    .iter()
                    .position(|&d| d == c)
                    .ok_or_else(|| format!("unclosed {c} at character {}", i + 1))?;
                out.push(Token::Quoted(chars[i + 1..i + 1 + end].iter().collect()));
                i += end + 2
            }
            _ if c.is_alphanumeric() || "_.-+".contains(c) => {
                let start = i;
                while i < chars.len() && (chars[i].is_alphanumeric() || "_.-+".contains(chars[i])) {
                    i += 1;
                }
                let w: String = chars[start..i].iter().collect();
                out.push(match w.as_str() {
                    "and" => Token::And,
                    "or" => Token::Or,
                    "not" => Token::Not,
                    _ => Token::Word(w),
                });
            }
            _ => return Err(format!("unexpected `{c}` at character {}", i + 1)),
        }
    }
    Ok(out)
}

struct Parser {
    toks: Vec<Token>,
    at: usize,
}

impl Parser {
    fn peek(&self) -> Option<&Token> {
        self.toks.get(self.at)
    }

    fn bump(&mut self) -> Option<Token> {
        let t = self.toks.get(self.at).cloned();
        self.at += 1;
        t
    }

    fn or(&mut self) -> Result<Expr, String> {
        let mut terms = vec![self.and()?];
        while self.peek() == Some(&Token::Or) {
            self.at += 1;
            terms.push(self.and()?);
        }
        Ok(if terms.len() == 1 {
            terms.pop().expect("one")
        } else {
            Expr::Or(terms)
        })
    }

    fn and(&mut self) -> Result<Expr, String> {
        let mut terms = vec![self.unary()?];
        while self.peek() == Some(&Token::And) {
            self.at += 1;
            terms.push(self.unary()?);
        }
        Ok(if terms.len() == 1 {
            terms.pop().expect("one")
        } else {
            Expr::And(terms)
        })
    }

    fn unary(&mut self) -> Result<Expr, String> {
        match self.bump() {
            Some(Token::Not) => Ok(Expr::Not(Box::new(self.unary()?))),
            Some(Token::Open) => {
                let e = self.or()?;
                match self.bump() {
                    Some(Token::Close) => Ok(e),
                    _ => Err("a `(` is not closed".into()),
                }
            }
            Some(Token::Word(name)) => {
                let op = match self.bump() {
                    Some(Token::Op(op)) => op,
                    _ => {
                        return Err(format!(
                            "`{name}` needs a comparison (=, !=, <, <=, >, >=) and a value"
                        ))
                    }
                };
                let value = match self.bump() {
                    Some(Token::Word(w)) => match w.parse::<f64>() {
                        Ok(x) => Field::Num(x),
                        Err(_) => Field::Text(w),
                    },
                    Some(Token::Quoted(q)) => Field::Text(q),
                    _ => return Err(format!("`{name}` is compared with nothing")),
                };
                if matches!(value, Field::Text(_)) && !matches!(op, Op::Eq | Op::Ne) {
                    return Err(format!("`{name}`: text compares only with = and !="));
                }
                Ok(Expr::Cmp { name, op, value })
            }
            Some(t) => Err(format!("expected a name, `not` or `(`, found {t:?}")),
            None => Err("the expression ends too soon".into()),
        }
    }
}

impl Filter {
    /// Parses an expression; the error says what is wrong where.
    pub fn parse(text: &str) -> Result<Filter, String> {
        let toks = tokens(text)?;
        if toks.is_empty() {
            return Err("the expression is empty".into());
        }
        let mut p = Parser { toks, at: 0 };
        let expr = p.or()?;
        if p.at < p.toks.len() {
            return Err(format!(
                "unexpected {:?} after a complete expression",
                p.toks[p.at]
            ));
        }
        Ok(Filter { expr })
    }

    /// The names the expression looks up, in order of appearance.
    pub fn names(&self) -> Vec<&str> {
        fn walk<'a>(e: &'a Expr, out: &mut Vec<&'a str>) {
            match e {
                Expr::Or(v) | Expr::And(v) => v.iter().for_each(|e| walk(e, out)),
                Expr::Not(e) => walk(e, out),
                Expr::Cmp { name, .. } => {
                    if !out.contains(&name.as_str()) {
                        out.push(name)
                    }
                }
            }
        }
        let mut out = Vec::new();
        walk(&self.expr, &mut out);
        out
    }

    /// Whether a job whose fields `lookup` gives matches.
    pub fn matches(&self, lookup: &dyn Fn(&str) -> Option<Field>) -> bool {
        fn eval(e: &Expr, lookup: &dyn Fn(&str) -> Option<Field>) -> bool {
            match e {
                Expr::Or(v) => v.iter().any(|e| eval(e, lookup)),
                Expr::And(v) => v.iter().all(|e| eval(e, lookup)),
                Expr::Not(e) => !eval(e, lookup),
                Expr::Cmp { name, op, value } => match (lookup(name), value) {
                    (Some(Field::Num(a)), Field::Num(b)) => {
                        // Equal within rounding: a resolved value written back from a
                        // metric need not be the literal's exact f64.
                        let eq = (a - b).abs() <= 1e-9 * a.abs().max(b.abs());
                        match op {
                            Op::Eq => eq,
                            Op::Ne => !eq,
                            Op::Lt => a < *b && !eq,
                            Op::Le => a < *b || eq,
                            Op::Gt => a > *b && !eq,
                            Op::Ge => a > *b || eq,
                        }
                    }
                    (Some(Field::Text(a)), Field::Text(b)) => match op {
                        Op::Eq => a == *b,
                        Op::Ne => a != *b,
                        _ => false,
                    },
                    // A number written as a word (`f=1e0`) against text, or a missing
                    // field: `!=` holds, the rest do not.
                    (Some(_), _) => *op == Op::Ne,
                    (None, _) => false,
                },
            }
        }
        eval(&self.expr, lookup)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job(name: &str) -> Option<Field> {
        match name {
            "f" => Some(Field::Num(0.86)),
            "force_scale" => Some(Field::Num(1.0)),
            "state" => Some(Field::Text("succeeded".into())),
            "convection" => Some(Field::Text("cui".into())),
            _ => None,
        }
    }

    fn m(text: &str) -> bool {
        Filter::parse(text).unwrap().matches(&job)
    }

    #[test]
    fn comparisons_and_logic() {
        assert!(m("f>0.5 and force_scale=1"));
        assert!(!m("f>1 and force_scale=1"));
        assert!(m("f>1 or force_scale==1"));
        assert!(m("f=0.86"));
        assert!(m("f<=0.86 && f>=0.86"));
        assert!(!m("f<0.86 || f>0.86"));
        assert!(m("state=succeeded and not convection='centred'"));
        assert!(m("!(state=failed) and convection=\"cui\""));
        assert!(m("(f>1 or state=succeeded) and force_scale!=2"));
        // A missing field matches no comparison.
        assert!(!m("re>5") && !m("re!=5"));
        // Text against a number.
        assert!(!m("state=1") && m("state!=1"));
    }

    #[test]
    fn names_in_order() {
        let f = Filter::parse("f>1 and (re=5 or f<3) and cycle2.mean_speed>0").unwrap();
        assert_eq!(f.names(), ["f", "re", "cycle2.mean_speed"]);
    }

    #[test]
    fn bad_expressions_say_why() {
        for (text, says) in [
            ("", "empty"),
            ("f >", "compared with nothing"),
            ("f", "needs a comparison"),
            ("(f>1", "not closed"),
            ("f>1 g<2", "unexpected"),
            ("state>'a'", "text compares only"),
            ("f>1 and", "ends too soon"),
            ("f @ 1", "unexpected `@`"),
            ("s='abc", "unclosed"),
        ] {
            let e = Filter::parse(text).unwrap_err();
            assert!(e.contains(says), "{text}: {e}");
        }
    }
}
