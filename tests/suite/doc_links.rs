//! Every relative link in the workspace's Markdown files resolves: the file
//! or folder it names exists inside the repository, and a `#fragment` names
//! a heading (by GitHub's anchor rule) or an explicit `id`/`name` anchor of
//! the target file. Links inside code blocks and code spans are not links;
//! links with a scheme (`https:`, `mailto:`) are not checked.

use std::collections::{BTreeMap, HashSet};
use std::path::{Component, Path, PathBuf};

/// The workspace root (the root package's manifest directory).
fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every `.md` file under `dir`, skipping build output and hidden folders.
fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display()))
        .map(|e| e.expect("a directory entry").path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if !(name.starts_with('.') || name == "target") {
                markdown_files(&path, out);
            }
        } else if name.ends_with(".md") {
            out.push(path);
        }
    }
}

/// The lines of `text` outside fenced code blocks: each line's 1-based
/// number, the line as written, and the line with its code spans blanked.
fn prose_lines(text: &str) -> Vec<(usize, &str, String)> {
    let mut fence: Option<(char, usize)> = None;
    let mut lines = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let trimmed = line.trim_start();
        let marker = trimmed.chars().next().filter(|c| *c == '`' || *c == '~');
        if let Some(c) = marker {
            let run = trimmed.chars().take_while(|x| *x == c).count();
            if run >= 3 {
                match fence {
                    None => fence = Some((c, run)),
                    Some((open, len)) if open == c && run >= len => fence = None,
                    Some(_) => {}
                }
                continue;
            }
        }
        if fence.is_none() {
            lines.push((i + 1, line, blank_code_spans(line)));
        }
    }
    lines
}

/// `line` with the contents of its code spans (`` `...` ``) replaced by
/// spaces, so that a link written as code is not read as one.
fn blank_code_spans(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut in_code = false;
    for c in line.chars() {
        if c == '`' {
            in_code = !in_code;
            out.push(c);
        } else if in_code {
            out.push(' ');
        } else {
            out.push(c);
        }
    }
    out
}

/// The link targets of `text` with their line numbers: inline links and
/// images `[..](target)`, reference definitions `[label]: target`, and
/// HTML `href="..."` / `src="..."`.
fn links(text: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    for (number, _, line) in prose_lines(text) {
        let mut rest = line.as_str();
        while let Some(at) = rest.find("](") {
            let after = &rest[at + 2..];
            let end = closing_paren(after);
            let inner = after[..end].trim();
            let target = match inner.strip_prefix('<') {
                Some(bracketed) => bracketed.split('>').next().unwrap_or(""),
                None => inner.split_whitespace().next().unwrap_or(""),
            };
            found.push((number, target.to_string()));
            rest = &after[end..];
        }
        let trimmed = line.trim_start();
        if trimmed.starts_with('[')
            && let Some(close) = trimmed.find("]:")
            && !trimmed[1..close].contains(']')
        {
            let target = trimmed[close + 2..].split_whitespace().next().unwrap_or("");
            found.push((number, target.to_string()));
        }
        for attribute in ["href=\"", "src=\""] {
            let mut rest = line.as_str();
            while let Some(at) = rest.find(attribute) {
                let after = &rest[at + attribute.len()..];
                let end = after.find('"').unwrap_or(after.len());
                found.push((number, after[..end].to_string()));
                rest = &after[end..];
            }
        }
    }
    found
}

/// The index of the parenthesis that closes a link target opened just
/// before `s` (targets may hold balanced parentheses).
fn closing_paren(s: &str) -> usize {
    let mut depth = 0usize;
    for (i, c) in s.char_indices() {
        match c {
            '(' => depth += 1,
            ')' if depth == 0 => return i,
            ')' => depth -= 1,
            _ => {}
        }
    }
    s.len()
}

/// GitHub's anchor of a heading's text: the rendered text lower-cased,
/// every character but letters, digits, spaces, `-` and `_` dropped, spaces
/// made hyphens.
fn slug(heading: &str) -> String {
    let rendered = render_inline(heading);
    rendered
        .chars()
        .filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_'))
        .flat_map(char::to_lowercase)
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The text a heading renders to, for its anchor: link syntax reduced to
/// its text, code and emphasis markers dropped (underscores inside code
/// spans stay, as GitHub keeps them).
fn render_inline(text: &str) -> String {
    let mut out = String::new();
    let mut rest = text;
    while let Some(at) = rest.find("](") {
        let before = &rest[..at];
        out.push_str(before);
        let after = &rest[at + 2..];
        let end = closing_paren(after);
        rest = after.get(end + 1..).unwrap_or("");
    }
    out.push_str(rest);
    let mut rendered = String::new();
    let mut in_code = false;
    for c in out.chars() {
        match c {
            '`' => in_code = !in_code,
            '[' | ']' | '!' if !in_code => {}
            '*' if !in_code => {}
            _ => rendered.push(c),
        }
    }
    rendered
}

/// The anchors a file defines: its ATX headings' slugs (repeats numbered
/// `-1`, `-2`, as GitHub does) and explicit `id="..."` / `name="..."`.
fn anchors(text: &str) -> HashSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut anchors = HashSet::new();
    for (_, written, line) in prose_lines(text) {
        let trimmed = written.trim_start();
        let hashes = trimmed.chars().take_while(|c| *c == '#').count();
        if (1..=6).contains(&hashes) && trimmed[hashes..].starts_with(' ') {
            let base = slug(trimmed[hashes..].trim().trim_end_matches('#').trim());
            let n = seen.entry(base.clone()).or_insert(0);
            let anchor = if *n == 0 {
                base.clone()
            } else {
                format!("{base}-{n}")
            };
            *n += 1;
            anchors.insert(anchor);
        }
        for attribute in ["id=\"", "name=\""] {
            let mut rest = line.as_str();
            while let Some(at) = rest.find(attribute) {
                let after = &rest[at + attribute.len()..];
                let end = after.find('"').unwrap_or(after.len());
                anchors.insert(after[..end].to_string());
                rest = &after[end..];
            }
        }
    }
    anchors
}

/// `path` with `.` and `..` resolved lexically; `None` when it climbs above
/// the root of the path.
fn normalise(path: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            other => out.push(other),
        }
    }
    Some(out)
}

/// Every broken relative link among `files` (paths relative to `root`), as
/// `file:line: message`; `read` gives a file's text, `None` when it does not
/// exist, and `is_dir` says whether a path is a folder.
fn broken_links(
    files: &[PathBuf],
    read: &dyn Fn(&Path) -> Option<String>,
    is_dir: &dyn Fn(&Path) -> bool,
) -> Vec<String> {
    let mut broken = Vec::new();
    for file in files {
        let text = read(file).unwrap_or_default();
        for (line, target) in links(&text) {
            let at = format!("{}:{line}: link `{target}`", file.display());
            if target.is_empty() {
                broken.push(format!("{at}: empty target"));
                continue;
            }
            if target.contains("://") || target.starts_with("mailto:") || target.starts_with("//") {
                continue;
            }
            if target.starts_with('/') {
                broken.push(format!("{at}: give the path relative to the file"));
                continue;
            }
            let (path, fragment) = match target.split_once('#') {
                Some((p, f)) => (p, Some(f)),
                None => (target.as_str(), None),
            };
            let resolved = if path.is_empty() {
                Some(file.clone())
            } else {
                normalise(&file.parent().unwrap_or(Path::new("")).join(path))
            };
            let Some(resolved) = resolved else {
                broken.push(format!("{at}: leads out of the repository"));
                continue;
            };
            let target_text = read(&resolved);
            if target_text.is_none() && !is_dir(&resolved) {
                broken.push(format!("{at}: {} does not exist", resolved.display()));
                continue;
            }
            if let Some(fragment) = fragment {
                let Some(target_text) = target_text
                    .filter(|_| resolved.extension().and_then(|e| e.to_str()) == Some("md"))
                else {
                    // Anchors into source files (GitHub's `#L10`) or folders
                    // are not checked.
                    continue;
                };
                if !anchors(&target_text).contains(fragment) {
                    broken.push(format!(
                        "{at}: {} has no heading or anchor `#{fragment}`",
                        resolved.display()
                    ));
                }
            }
        }
    }
    broken
}

#[test]
fn every_relative_link_in_the_markdown_files_resolves() {
    let root = root();
    let mut files = Vec::new();
    markdown_files(root, &mut files);
    let files: Vec<PathBuf> = files
        .iter()
        .map(|f| f.strip_prefix(root).expect("under the root").to_path_buf())
        .collect();
    for expected in ["README.md", "CHANGELOG.md", "docs/README.md"] {
        assert!(
            files.iter().any(|f| f == Path::new(expected)),
            "{expected} not found among {files:?}"
        );
    }
    let read = |p: &Path| {
        let full = root.join(p);
        if full.is_file() {
            // Binary targets (images) count as existing; their text is empty.
            Some(std::fs::read_to_string(&full).unwrap_or_default())
        } else {
            None
        }
    };
    let is_dir = |p: &Path| root.join(p).is_dir();
    let broken = broken_links(&files, &read, &is_dir);
    assert!(
        broken.is_empty(),
        "{} broken links:\n{}",
        broken.len(),
        broken.join("\n")
    );
}

#[test]
fn anchors_follow_githubs_rule() {
    // Anchors GitHub gives these headings (as linked from its rendered pages).
    assert_eq!(
        slug("Multiple shooting: real-time iteration and convergence at long horizons"),
        "multiple-shooting-real-time-iteration-and-convergence-at-long-horizons"
    );
    assert_eq!(
        slug("A QP solver for the optimal-control structure (`nmpc_core::ocp_qp`)"),
        "a-qp-solver-for-the-optimal-control-structure-nmpc_coreocp_qp"
    );
    assert_eq!(slug("`[controller]`"), "controller");
    assert_eq!(
        slug("Does fuzzy scheduling beat fixed weights?"),
        "does-fuzzy-scheduling-beat-fixed-weights"
    );
    assert_eq!(slug("The [report](x.md) page"), "the-report-page");
    let text = "# Tests\n\n## Tests\n\n```\n# Not a heading\n```\n<a id=\"choices\"></a>\n";
    let found = anchors(text);
    for anchor in ["tests", "tests-1", "choices"] {
        assert!(found.contains(anchor), "{anchor} missing from {found:?}");
    }
    assert!(!found.contains("not-a-heading"));
}

#[test]
fn links_in_code_are_not_links_and_titles_are_not_targets() {
    let text = "See [a](a.md \"title\") and `[b](b.md)`.\n\n```\n[c](c.md)\n```\n\
                [d]: d.md\n![e](img/e.svg) <img src=\"f.png\">\n";
    let found: Vec<String> = links(text).into_iter().map(|(_, t)| t).collect();
    assert_eq!(found, ["a.md", "d.md", "img/e.svg", "f.png"]);
}

#[test]
fn broken_files_anchors_and_escapes_are_reported_with_their_lines() {
    let files: BTreeMap<&str, &str> = [
        (
            "docs/a.md",
            "# Title\n[ok](b.md#part) [ok](#title) [ok](../src)\n[gone](c.md)\n\
             [no anchor](b.md#whole)\n[out](../../x.md) [web](https://example.org/y)\n",
        ),
        ("docs/b.md", "## Part\n"),
    ]
    .into_iter()
    .collect();
    let read = |p: &Path| files.get(p.to_str().unwrap()).map(|s| s.to_string());
    let is_dir = |p: &Path| p == Path::new("src");
    let broken = broken_links(&[PathBuf::from("docs/a.md")], &read, &is_dir);
    assert_eq!(
        broken,
        [
            "docs/a.md:3: link `c.md`: docs/c.md does not exist",
            "docs/a.md:4: link `b.md#whole`: docs/b.md has no heading or anchor `#whole`",
            "docs/a.md:5: link `../../x.md`: leads out of the repository",
        ]
    );
}
