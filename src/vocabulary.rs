//! How a message names a setting. The library's messages write a setting as `⟨name⟩`, or with a
//! value as `⟨name=value⟩` (the name as the command line spells it, without dashes), and each
//! edge words them for its users: the CLI as flags, Python as keywords, the service as its
//! JSON request fields.

/// The words of one edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Vocabulary {
    /// The command line: `--v-max`, `--velocity comprehensive`.
    Flags,
    /// Python's keywords: `v_max`, `velocity="comprehensive"`, `iterations=3`.
    Python,
    /// The service's JSON request fields: `"v_max"`, `"velocity": "comprehensive"`.
    Json,
}

/// The marks around a setting in a library message.
const OPEN: char = '⟨';
const CLOSE: char = '⟩';

/// `name` marked as a setting for a message, with `value` when given.
pub fn setting(name: &str, value: Option<&str>) -> String {
    match value {
        Some(v) => format!("{OPEN}{name}={v}{CLOSE}"),
        None => format!("{OPEN}{name}{CLOSE}"),
    }
}

impl Vocabulary {
    /// The setting `name` (spelled as on the command line without dashes), with `value`.
    pub fn name(self, name: &str, value: Option<&str>) -> String {
        let keyword = || name.replace('-', "_");
        // A repeatable `NAME=VALUE` setting (`--range x0=MIN:MAX`) is a list of such strings in
        // Python and in a request.
        let quoted = |v: &str| {
            if v.parse::<f64>().is_ok() {
                v.to_string()
            } else if v.contains('=') {
                format!("[\"{v}\"]")
            } else {
                format!("\"{v}\"")
            }
        };
        match (self, value) {
            (Self::Flags, None) => format!("--{name}"),
            (Self::Flags, Some(v)) => format!("--{name} {v}"),
            (Self::Python, None) => keyword(),
            (Self::Python, Some(v)) => format!("{}={}", keyword(), quoted(v)),
            (Self::Json, None) => format!("\"{}\"", keyword()),
            (Self::Json, Some(v)) => format!("\"{}\": {}", keyword(), quoted(v)),
        }
    }

    /// `text` with every marked setting in these words; unmarked text as it is.
    pub fn words(self, text: &str) -> String {
        let mut out = String::with_capacity(text.len());
        let mut rest = text;
        while let Some(open) = rest.find(OPEN) {
            out.push_str(&rest[..open]);
            let after = &rest[open + OPEN.len_utf8()..];
            let Some(close) = after.find(CLOSE) else {
                out.push_str(&rest[open..]);
                return out;
            };
            let marked = &after[..close];
            out.push_str(&match marked.split_once('=') {
                Some((name, value)) => self.name(name, Some(value)),
                None => self.name(marked, None),
            });
            rest = &after[close + CLOSE.len_utf8()..];
        }
        out.push_str(rest);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_edge_words_a_marked_setting_its_own_way() {
        let text = "leave ⟨c2⟩ out, or give ⟨velocity=comprehensive:7⟩ and ⟨v-max=0.5⟩";
        assert_eq!(
            Vocabulary::Flags.words(text),
            "leave --c2 out, or give --velocity comprehensive:7 and --v-max 0.5"
        );
        assert_eq!(
            Vocabulary::Python.words(text),
            "leave c2 out, or give velocity=\"comprehensive:7\" and v_max=0.5"
        );
        assert_eq!(
            Vocabulary::Json.words(text),
            "leave \"c2\" out, or give \"velocity\": \"comprehensive:7\" and \"v_max\": 0.5"
        );
    }

    #[test]
    fn a_repeatable_name_value_setting_is_a_list_outside_the_command_line() {
        let text = setting("range", Some("x0=MIN:MAX"));
        assert_eq!(Vocabulary::Flags.words(&text), "--range x0=MIN:MAX");
        assert_eq!(Vocabulary::Python.words(&text), "range=[\"x0=MIN:MAX\"]");
        assert_eq!(Vocabulary::Json.words(&text), "\"range\": [\"x0=MIN:MAX\"]");
    }

    #[test]
    fn unmarked_text_and_a_mark_left_open_stay_as_they_are() {
        for text in ["no settings here", "a ⟨ without its end", ""] {
            assert_eq!(Vocabulary::Python.words(text), text);
        }
        assert_eq!(
            Vocabulary::Flags.words(&setting("lags", Some("N,N"))),
            "--lags N,N"
        );
    }
}
