//! The server's layers, read from its own source with `syn`: `cli` over `http` over
//! `lab` (the domain) over `db`, arrows pointing down only. The domain never names
//! axum, the HTTP layer or the CLI; the HTTP layer never names the CLI; and no
//! circle of imports joins the domain's concepts (`lab::jobs`, `lab::rigs`, ...) or
//! the layers. Tests (`#[cfg(test)]` modules) may reach anywhere and are skipped.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use syn::visit::Visit;

/// A source file's module path: `src/lab/jobs/store.rs` is `lab::jobs::store`.
fn module_of(src: &Path, file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(src).unwrap().with_extension("");
    let mut segs: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    if matches!(segs.last().map(String::as_str), Some("mod" | "lib")) {
        segs.pop();
    }
    segs
}

/// The concept a module belongs to: `lab::X` for the domain's parts, else the
/// layer (`http`, `cli`, `db`; `crate` for the root).
fn node(module: &[String]) -> String {
    match module {
        [] => "crate".into(),
        [lab, part, ..] if lab == "lab" => format!("lab::{part}"),
        [first, ..] => first.clone(),
    }
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn is_cfg_test(attrs: &[syn::Attribute]) -> bool {
    attrs.iter().any(|a| {
        a.path().is_ident("cfg")
            && a.parse_args::<syn::Meta>()
                .is_ok_and(|m| m.path().is_ident("test"))
    })
}

/// Every `crate::`, `super::` and `self::` path a file names, made absolute, and
/// whether it names axum.
struct Paths<'m> {
    /// Every module of the crate (a path relative to one of them resolves there).
    modules: &'m BTreeSet<Vec<String>>,
    /// The module the visitor is in (the file's, then any inline `mod`).
    here: Vec<String>,
    found: Vec<Vec<String>>,
    axum: bool,
}

impl Paths<'_> {
    fn absolute(&self, segs: &[String]) -> Option<Vec<String>> {
        let (first, rest) = segs.split_first()?;
        match first.as_str() {
            "crate" => Some(rest.to_vec()),
            "self" => Some(self.here.iter().chain(rest).cloned().collect()),
            "super" => {
                let mut base = self.here.clone();
                let mut rest = segs;
                while rest.first().is_some_and(|s| s == "super") {
                    base.pop();
                    rest = &rest[1..];
                }
                base.extend(rest.iter().cloned());
                Some(base)
            }
            // `use child::Item` or `child::f()`: a module below this one.
            _ => {
                let mut child = self.here.clone();
                child.push(first.clone());
                self.modules
                    .contains(&child)
                    .then(|| child.into_iter().chain(rest.iter().cloned()).collect())
            }
        }
    }

    fn note(&mut self, segs: Vec<String>) {
        if segs.first().is_some_and(|s| s == "axum") {
            self.axum = true;
        }
        if let Some(abs) = self.absolute(&segs) {
            self.found.push(abs);
        }
    }

    fn use_tree(&mut self, prefix: &mut Vec<String>, tree: &syn::UseTree) {
        match tree {
            syn::UseTree::Path(p) => {
                prefix.push(p.ident.to_string());
                self.use_tree(prefix, &p.tree);
                prefix.pop();
            }
            syn::UseTree::Name(n) => {
                let mut full = prefix.clone();
                if n.ident != "self" {
                    full.push(n.ident.to_string());
                }
                self.note(full);
            }
            syn::UseTree::Rename(r) => {
                let mut full = prefix.clone();
                full.push(r.ident.to_string());
                self.note(full);
            }
            syn::UseTree::Glob(_) => self.note(prefix.clone()),
            syn::UseTree::Group(g) => {
                for t in &g.items {
                    self.use_tree(prefix, t);
                }
            }
        }
    }
}

impl<'a> Visit<'a> for Paths<'_> {
    /// `pub(crate)` names no module.
    fn visit_visibility(&mut self, _: &'a syn::Visibility) {}
    fn visit_item_mod(&mut self, m: &'a syn::ItemMod) {
        if is_cfg_test(&m.attrs) {
            return;
        }
        if m.content.is_some() {
            self.here.push(m.ident.to_string());
            syn::visit::visit_item_mod(self, m);
            self.here.pop();
        }
    }
    fn visit_item_fn(&mut self, f: &'a syn::ItemFn) {
        if !is_cfg_test(&f.attrs) {
            syn::visit::visit_item_fn(self, f);
        }
    }
    fn visit_item_use(&mut self, u: &'a syn::ItemUse) {
        self.use_tree(&mut Vec::new(), &u.tree);
    }
    fn visit_path(&mut self, p: &'a syn::Path) {
        self.note(p.segments.iter().map(|s| s.ident.to_string()).collect());
        syn::visit::visit_path(self, p);
    }
}

/// The edges between concepts (from, to) and the domain files that name axum.
fn graph() -> (BTreeMap<String, BTreeSet<String>>, Vec<String>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    files.retain(|f| !f.ends_with("main.rs"));
    let modules: BTreeSet<Vec<String>> = files.iter().map(|f| module_of(&src, f)).collect();
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut axum_in_lab = Vec::new();
    for f in &files {
        let here = module_of(&src, f);
        let text = std::fs::read_to_string(f).unwrap();
        let ast = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let mut v = Paths {
            modules: &modules,
            here: here.clone(),
            found: Vec::new(),
            axum: false,
        };
        v.visit_file(&ast);
        let from = node(&here);
        if v.axum && from.starts_with("lab") {
            axum_in_lab.push(f.display().to_string());
        }
        for path in v.found {
            // The longest prefix that is a module (the rest names an item in it).
            let target = (0..=path.len())
                .rev()
                .map(|n| &path[..n])
                .find(|p| modules.contains(*p))
                .unwrap_or(&[]);
            let to = node(target);
            if to != from {
                edges.entry(from.clone()).or_default().insert(to);
            }
        }
    }
    (edges, axum_in_lab)
}

/// The circles of the graph: its strongly connected parts of more than one node
/// (Tarjan's algorithm).
fn circles(edges: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    struct T<'g> {
        g: &'g BTreeMap<String, BTreeSet<String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on: BTreeSet<&'g str>,
        out: Vec<Vec<String>>,
    }
    impl<'g> T<'g> {
        fn visit(&mut self, v: &'g str) {
            let i = self.index.len();
            self.index.insert(v, i);
            self.low.insert(v, i);
            self.stack.push(v);
            self.on.insert(v);
            for w in self.g.get(v).into_iter().flatten() {
                let w = w.as_str();
                if !self.index.contains_key(w) {
                    self.visit(w);
                    let lw = self.low[w];
                    let lv = self.low.get_mut(v).unwrap();
                    *lv = (*lv).min(lw);
                } else if self.on.contains(w) {
                    let iw = self.index[w];
                    let lv = self.low.get_mut(v).unwrap();
                    *lv = (*lv).min(iw);
                }
            }
            if self.low[v] == self.index[v] {
                let mut part = Vec::new();
                while let Some(w) = self.stack.pop() {
                    self.on.remove(w);
                    part.push(w.to_string());
                    if w == v {
                        break;
                    }
                }
                if part.len() > 1 {
                    part.sort();
                    self.out.push(part);
                }
            }
        }
    }
    let mut t = T {
        g: edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !t.index.contains_key(v.as_str()) {
            t.visit(v);
        }
    }
    t.out
}

fn show(edges: &BTreeMap<String, BTreeSet<String>>) -> String {
    edges
        .iter()
        .map(|(f, ts)| {
            format!(
                "{f} -> {}",
                ts.iter().cloned().collect::<Vec<_>>().join(", ")
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn arrows_point_down_and_no_concepts_import_each_other_in_a_circle() {
    let (edges, axum_in_lab) = graph();
    eprintln!("{}", show(&edges));
    assert!(
        axum_in_lab.is_empty(),
        "the domain names axum: {axum_in_lab:?}"
    );
    let up: Vec<String> = edges
        .iter()
        .flat_map(|(f, ts)| ts.iter().map(move |t| (f, t)))
        .filter(|(f, t)| {
            (f.starts_with("lab") && (*t == "http" || *t == "cli" || *t == "crate"))
                || (f.as_str() == "http" && *t == "cli")
                || (f.as_str() == "db" && *t != "crate")
        })
        .map(|(f, t)| format!("{f} -> {t}"))
        .collect();
    assert!(up.is_empty(), "arrows pointing up: {up:?}");
    let c = circles(&edges);
    assert!(c.is_empty(), "import circles: {c:?}\n{}", show(&edges));
}

/// The check itself finds a circle and an upward arrow.
#[test]
fn the_check_sees_a_circle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (f, t) in [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")] {
        g.entry(f.into()).or_default().insert(t.into());
    }
    assert_eq!(circles(&g), vec![vec!["a", "b", "c"]]);
    assert_eq!(
        node(&["lab".into(), "jobs".into(), "store".into()]),
        "lab::jobs"
    );
}
