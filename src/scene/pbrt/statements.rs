//! Tokens → statements: a directive, its positional arguments and its parameter list.
//! `Include`/`Import` are followed here (their files' tokens are spliced in), so the rest of
//! the loader sees one stream of statements, each with the file, line and column it came
//! from.

use super::lexer::{Kind, LexError, Lexer, Pos, Token};
use super::params::{is_known_type, Param, ParamSet, Value};
use crate::scene::unknown_keys::edit_distance;

/// Every directive of pbrt-v4's format (and v3's `WorldEnd`, accepted and ignored), for the
/// "did you mean" of a misspelt one.
pub const DIRECTIVES: &[&str] = &[
    "Accelerator",
    "ActiveTransform",
    "AreaLightSource",
    "Attribute",
    "AttributeBegin",
    "AttributeEnd",
    "Camera",
    "ColorSpace",
    "ConcatTransform",
    "CoordinateSystem",
    "CoordSysTransform",
    "Film",
    "Identity",
    "Import",
    "Include",
    "Integrator",
    "LightSource",
    "LookAt",
    "MakeNamedMaterial",
    "MakeNamedMedium",
    "Material",
    "MediumInterface",
    "NamedMaterial",
    "ObjectBegin",
    "ObjectEnd",
    "ObjectInstance",
    "Option",
    "PixelFilter",
    "ReverseOrientation",
    "Rotate",
    "Sampler",
    "Scale",
    "Shape",
    "Texture",
    "Transform",
    "TransformBegin",
    "TransformEnd",
    "TransformTimes",
    "Translate",
    "WorldBegin",
    "WorldEnd",
];

/// A positional argument.
#[derive(Debug, Clone, PartialEq)]
pub enum Arg {
    Num(f64),
    Str(String),
    /// A bracketed list of numbers (`Transform [ … ]`).
    List(Vec<f64>),
}

#[derive(Debug, Clone)]
pub struct Statement {
    pub directive: &'static str,
    pub args: Vec<Arg>,
    pub params: ParamSet,
    pub pos: Pos,
}

/// A problem at a position (turned into "file:line:column: message" by the loader).
#[derive(Debug, Clone, PartialEq)]
pub struct PbrtError {
    pub pos: Pos,
    pub message: String,
}

impl From<LexError> for PbrtError {
    fn from(e: LexError) -> Self {
        PbrtError { pos: e.pos, message: e.message }
    }
}

impl From<super::params::ParamError> for PbrtError {
    fn from(e: super::params::ParamError) -> Self {
        PbrtError { pos: e.pos, message: e.message }
    }
}

/// The positional arguments a directive takes: numbers, strings, or a bracketed list.
#[derive(Clone, Copy)]
enum Shape {
    None,
    Numbers(usize),
    Strings(usize),
    /// `Transform`/`ConcatTransform`: 16 numbers, bracketed or not.
    Matrix,
    /// `Texture "name" "type" "class"`.
    Texture,
    /// `ActiveTransform StartTime`: one unquoted keyword (pbrt-v4 writes it bare; a quoted
    /// one is accepted too).
    Keyword,
}

fn arguments(directive: &str) -> Shape {
    match directive {
        "Translate" | "Scale" => Shape::Numbers(3),
        "Rotate" => Shape::Numbers(4),
        "LookAt" => Shape::Numbers(9),
        "TransformTimes" => Shape::Numbers(2),
        "Transform" | "ConcatTransform" => Shape::Matrix,
        "Texture" => Shape::Texture,
        "Camera" | "Sampler" | "Film" | "Integrator" | "PixelFilter" | "Accelerator"
        | "ColorSpace" | "Shape" | "Material" | "NamedMaterial" | "MakeNamedMaterial"
        | "LightSource" | "AreaLightSource" | "CoordinateSystem" | "CoordSysTransform"
        | "ObjectBegin" | "ObjectInstance" | "Include" | "Import" | "MakeNamedMedium"
        | "Attribute" => Shape::Strings(1),
        "ActiveTransform" => Shape::Keyword,
        "MediumInterface" => Shape::Strings(1),
        "Option" => Shape::None,
        _ => Shape::None,
    }
}

/// Whether the directive takes a parameter list after its positional arguments.
fn takes_params(directive: &str) -> bool {
    matches!(
        directive,
        "Camera"
            | "Sampler"
            | "Film"
            | "Integrator"
            | "PixelFilter"
            | "Accelerator"
            | "Shape"
            | "Material"
            | "MakeNamedMaterial"
            | "LightSource"
            | "AreaLightSource"
            | "Texture"
            | "MakeNamedMedium"
            | "Attribute"
            | "Option"
    )
}

/// Reads a file's bytes for an `Include`: the loader's callback, which checks the file and
/// records it, returning its index in the list of files.
pub type Opener<'a> = dyn FnMut(&str, Pos) -> Result<(usize, Vec<u8>), PbrtError> + 'a;

/// Deepest nesting of `Include`s (a file including itself stops here).
pub const MAX_INCLUDE_DEPTH: usize = 32;

/// The statement stream over a main file and the files it includes.
pub struct Statements<'a> {
    /// One lexer per open file, innermost last; each owns its file's bytes.
    stack: Vec<(Box<[u8]>, usize, LexState)>,
    peeked: Option<Token>,
    open: &'a mut Opener<'a>,
    last_pos: Pos,
}

/// A lexer's resumable state (the lexer borrows its bytes, so it is rebuilt per token).
#[derive(Clone, Copy)]
struct LexState {
    at: usize,
    line: usize,
    line_start: usize,
}

impl From<(usize, usize, usize)> for LexState {
    fn from((at, line, line_start): (usize, usize, usize)) -> Self {
        LexState { at, line, line_start }
    }
}

impl<'a> Statements<'a> {
    pub fn new(bytes: Vec<u8>, file: usize, open: &'a mut Opener<'a>) -> Statements<'a> {
        let start = Lexer::new(&bytes, file).state();
        Statements {
            stack: vec![(bytes.into_boxed_slice(), file, start.into())],
            peeked: None,
            open,
            last_pos: Pos { file, line: 1, column: 1 },
        }
    }

    /// The next token of the innermost file, moving out of files that end.
    fn raw_next(&mut self) -> Result<Option<Token>, PbrtError> {
        loop {
            let Some((bytes, file, state)) = self.stack.last_mut() else { return Ok(None) };
            let mut lexer = Lexer::resume(bytes, *file, state.at, state.line, state.line_start);
            let token = lexer.next_token()?;
            let (at, line, line_start) = lexer.state();
            *state = LexState { at, line, line_start };
            match token {
                Some(t) => {
                    self.last_pos = t.pos;
                    return Ok(Some(t));
                }
                None => {
                    self.stack.pop();
                }
            }
        }
    }

    fn next(&mut self) -> Result<Option<Token>, PbrtError> {
        match self.peeked.take() {
            Some(t) => Ok(Some(t)),
            None => self.raw_next(),
        }
    }

    fn peek(&mut self) -> Result<Option<&Token>, PbrtError> {
        if self.peeked.is_none() {
            self.peeked = self.raw_next()?;
        }
        Ok(self.peeked.as_ref())
    }

    fn eof(&self, what: &str) -> PbrtError {
        PbrtError { pos: self.last_pos, message: format!("the file ends before {what}") }
    }

    fn number(&mut self, directive: &str) -> Result<f64, PbrtError> {
        let t = self.next()?.ok_or_else(|| self.eof(&format!("{directive}'s arguments")))?;
        match &t.kind {
            Kind::Word(w) => parse_number(w).ok_or_else(|| PbrtError {
                pos: t.pos,
                message: format!("{directive}: expected a finite number, got `{}`", printable(w)),
            }),
            other => Err(PbrtError {
                pos: t.pos,
                message: format!("{directive}: expected a number, got {}", describe(other)),
            }),
        }
    }

    fn string(&mut self, directive: &str) -> Result<String, PbrtError> {
        let t = self.next()?.ok_or_else(|| self.eof(&format!("{directive}'s arguments")))?;
        match t.kind {
            Kind::Str(s) => Ok(s),
            other => Err(PbrtError {
                pos: t.pos,
                message: format!("{directive}: expected a quoted string, got {}", describe(&other)),
            }),
        }
    }

    /// The next statement, `None` at the end of the main file. `Include`/`Import` never
    /// come out: their files' statements do.
    pub fn next_statement(&mut self) -> Result<Option<Statement>, PbrtError> {
        loop {
            let Some(token) = self.next()? else { return Ok(None) };
            let pos = token.pos;
            let word = match token.kind {
                Kind::Word(w) => w,
                other => {
                    return Err(PbrtError {
                        pos,
                        message: format!("expected a directive, got {}", describe(&other)),
                    })
                }
            };
            let Some(&directive) = DIRECTIVES.iter().find(|d| **d == word) else {
                return Err(PbrtError { pos, message: unknown_directive(&word) });
            };
            let args = self.arguments(directive)?;
            let params = if takes_params(directive) { self.params()? } else { ParamSet::default() };
            if directive == "Include" || directive == "Import" {
                let Some(Arg::Str(name)) = args.first() else { unreachable_args(pos)? };
                if self.stack.len() >= MAX_INCLUDE_DEPTH {
                    return Err(PbrtError {
                        pos,
                        message: format!(
                            "{directive} \"{name}\": included files nest more than \
                             {MAX_INCLUDE_DEPTH} deep (does a file include itself?)"
                        ),
                    });
                }
                let (file, bytes) = (self.open)(name, pos)?;
                let start = Lexer::new(&bytes, file).state();
                self.stack.push((bytes.into_boxed_slice(), file, start.into()));
                continue;
            }
            return Ok(Some(Statement { directive, args, params, pos }));
        }
    }

    fn arguments(&mut self, directive: &'static str) -> Result<Vec<Arg>, PbrtError> {
        Ok(match arguments(directive) {
            Shape::None => Vec::new(),
            Shape::Numbers(n) => {
                (0..n).map(|_| self.number(directive).map(Arg::Num)).collect::<Result<_, _>>()?
            }
            Shape::Strings(n) => {
                (0..n).map(|_| self.string(directive).map(Arg::Str)).collect::<Result<_, _>>()?
            }
            Shape::Texture => {
                (0..3).map(|_| self.string(directive).map(Arg::Str)).collect::<Result<_, _>>()?
            }
            Shape::Keyword => {
                let t = self.next()?.ok_or_else(|| self.eof(&format!("{directive}'s keyword")))?;
                match t.kind {
                    Kind::Word(w) | Kind::Str(w) => vec![Arg::Str(w)],
                    other => {
                        return Err(PbrtError {
                            pos: t.pos,
                            message: format!(
                                "{directive}: expected StartTime, EndTime or All, got {}",
                                describe(&other)
                            ),
                        })
                    }
                }
            }
            Shape::Matrix => {
                let bracketed = matches!(self.peek()?, Some(Token { kind: Kind::Open, .. }));
                if bracketed {
                    self.next()?;
                }
                let mut m = Vec::with_capacity(16);
                for _ in 0..16 {
                    m.push(self.number(directive)?);
                }
                if bracketed {
                    let t = self.next()?.ok_or_else(|| self.eof("the matrix's `]`"))?;
                    if t.kind != Kind::Close {
                        return Err(PbrtError {
                            pos: t.pos,
                            message: format!("{directive}: expected `]` after 16 numbers"),
                        });
                    }
                }
                vec![Arg::List(m)]
            }
        })
    }

    fn params(&mut self) -> Result<ParamSet, PbrtError> {
        let mut set = ParamSet::default();
        while let Some(Token { kind: Kind::Str(_), .. }) = self.peek()? {
            let Some(Token { kind: Kind::Str(decl), pos }) = self.next()? else { break };
            let words: Vec<&str> = decl.split_whitespace().collect();
            let [ty, name] = words.as_slice() else {
                return Err(PbrtError {
                    pos,
                    message: format!(
                        "expected a parameter declaration \"type name\", got \"{}\"",
                        printable(&decl)
                    ),
                });
            };
            if !is_known_type(ty) {
                let mut message = format!("unknown parameter type `{}`", printable(ty));
                if let Some(s) = suggestion(ty, super::params::KNOWN_TYPES) {
                    message.push_str(&format!(" (did you mean `{s}`?)"));
                }
                return Err(PbrtError { pos, message });
            }
            let values = self.values(ty, name, pos)?;
            set.params.push(Param::new(ty, name, values, pos));
        }
        Ok(set)
    }

    fn values(&mut self, ty: &str, name: &str, pos: Pos) -> Result<Vec<Value>, PbrtError> {
        let what = format!("the value of \"{ty} {name}\"");
        let t = self.next()?.ok_or_else(|| self.eof(&what))?;
        let mut out = Vec::new();
        match t.kind {
            Kind::Open => loop {
                let t =
                    self.next()?.ok_or_else(|| self.eof(&format!("the `]` of \"{ty} {name}\"")))?;
                if t.kind == Kind::Close {
                    break;
                }
                out.push(value(ty, name, t)?);
            },
            _ => out.push(value(ty, name, t)?),
        }
        if out.is_empty() {
            return Err(PbrtError { pos, message: format!("\"{ty} {name}\" has no values") });
        }
        Ok(out)
    }
}

fn unreachable_args<T>(pos: Pos) -> Result<T, PbrtError> {
    Err(PbrtError { pos, message: "internal error: missing argument".into() })
}

fn value(ty: &str, name: &str, t: Token) -> Result<Value, PbrtError> {
    let bad = |message: String| PbrtError { pos: t.pos, message };
    match (ty, t.kind) {
        ("bool", Kind::Word(w) | Kind::Str(w)) => match w.as_str() {
            "true" => Ok(Value::Bool(true)),
            "false" => Ok(Value::Bool(false)),
            _ => Err(bad(format!(
                "\"{ty} {name}\": expected true or false, got `{}`",
                printable(&w)
            ))),
        },
        ("string" | "texture" | "spectrum", Kind::Str(s)) => Ok(Value::Str(s)),
        (_, Kind::Word(w)) => match w.parse::<f64>() {
            Ok(x) => Ok(Value::Num(x)),
            Err(_) => Err(bad(format!("\"{ty} {name}\": `{}` is not a number", printable(&w)))),
        },
        (_, Kind::Str(s)) => Err(bad(format!(
            "\"{ty} {name}\": expected numbers, got the string \"{}\"",
            printable(&s)
        ))),
        (_, other) => Err(bad(format!("\"{ty} {name}\": unexpected {}", describe(&other)))),
    }
}

fn parse_number(w: &str) -> Option<f64> {
    w.parse::<f64>().ok().filter(|x| x.is_finite())
}

fn printable(s: &str) -> String {
    let short: String = s.chars().take(60).collect();
    crate::scene::error::printable(&short)
}

fn describe(kind: &Kind) -> String {
    match kind {
        Kind::Str(s) => format!("the string \"{}\"", printable(s)),
        Kind::Word(w) => format!("`{}`", printable(w)),
        Kind::Open => "`[`".into(),
        Kind::Close => "`]`".into(),
    }
}

/// The closest of `candidates` to `word`, if close enough to be a misspelling (or equal
/// ignoring case).
pub fn suggestion(word: &str, candidates: &[&'static str]) -> Option<&'static str> {
    let lower = word.to_ascii_lowercase();
    candidates
        .iter()
        .map(|c| (edit_distance(&lower, &c.to_ascii_lowercase()), *c))
        .filter(|(d, _)| *d <= 2.max(word.len() / 4))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

fn unknown_directive(word: &str) -> String {
    if parse_number(word).is_some() {
        return format!("`{word}` where a directive was expected (too many arguments before it?)");
    }
    let mut message = format!("unknown directive `{}`", printable(word));
    if let Some(s) = suggestion(word, DIRECTIVES) {
        message.push_str(&format!(" (did you mean `{s}`?)"));
    }
    message
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<Statement>, PbrtError> {
        let mut open = |name: &str, pos: Pos| -> Result<(usize, Vec<u8>), PbrtError> {
            match name {
                "inc.pbrt" => Ok((1, b"Translate 1 2 3\n".to_vec())),
                "self.pbrt" => Ok((2, b"Include \"self.pbrt\"".to_vec())),
                _ => Err(PbrtError { pos, message: format!("cannot open {name}") }),
            }
        };
        let mut s = Statements::new(text.as_bytes().to_vec(), 0, &mut open);
        std::iter::from_fn(|| s.next_statement().transpose()).collect()
    }

    #[test]
    fn statements_with_arguments_and_parameters() {
        let s = parse(
            "LookAt 0 0 -1  0 0 0  0 1 0\nShape \"trianglemesh\" \"point3 P\" [0 0 0 1 0 0 0 1 0]\n\
             \"integer indices\" [0 1 2] \"bool x\" \"true\"\nTransform [1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1]\n\
             Include \"inc.pbrt\" WorldBegin",
        )
        .unwrap();
        let names: Vec<_> = s.iter().map(|s| s.directive).collect();
        assert_eq!(names, ["LookAt", "Shape", "Transform", "Translate", "WorldBegin"]);
        assert_eq!(s[0].args.len(), 9);
        assert_eq!(s[1].params.ints("indices").unwrap().unwrap(), [0, 1, 2]);
        assert!(s[1].params.bool("x", false).unwrap());
        assert_eq!(s[3].pos.file, 1);
        assert_eq!((s[4].pos.line, s[4].pos.column), (5, 20));
    }

    #[test]
    fn misspelt_and_malformed_statements_are_errors_with_positions() {
        let e = parse("WorldBegin\n  Shpae \"sphere\"").unwrap_err();
        assert_eq!((e.pos.line, e.pos.column), (2, 3));
        assert!(e.message.contains("did you mean `Shape`"), "{}", e.message);
        let e = parse("LookAt 0 0 0 1 1 1 0 1").unwrap_err();
        assert!(e.message.contains("ends before"), "{}", e.message);
        let e = parse("Translate 1 nan 0").unwrap_err();
        assert!(e.message.contains("finite"), "{}", e.message);
        let e = parse("Shape \"sphere\" \"flaot radius\" 1").unwrap_err();
        assert!(e.message.contains("did you mean `float`"), "{}", e.message);
        let e = parse("Shape \"sphere\" \"float radius\" [ 1").unwrap_err();
        assert!(e.message.contains("`]`"), "{}", e.message);
        let e = parse("Include \"missing.pbrt\"").unwrap_err();
        assert!(e.message.contains("cannot open missing.pbrt"));
        let e = parse("Include \"self.pbrt\"").unwrap_err();
        assert!(e.message.contains("nest more than"), "{}", e.message);
        let e = parse("Scale 1 1 1 1").unwrap_err();
        assert!(e.message.contains("too many arguments"), "{}", e.message);
    }
}
