// The flexcontrol report template (Typst). Every variable text comes from data.json,
// written by flexcontrol.report.build; user text is never parsed as markup.
#let data = json("data.json")
#set document(title: data.title)
#set page(paper: "a4", margin: (x: 2cm, y: 2.2cm),
  footer: context [#set text(7.5pt, fill: luma(90)); #data.footer #h(1fr) #counter(page).display("1 / 1", both: true)])
#set text(size: 10pt)
#set par(justify: true)
#set heading(numbering: "1.1")
#show figure.where(kind: table): set figure.caption(position: top)
#show figure: set block(breakable: false)
#set table(stroke: 0.4pt + luma(150), inset: 4pt)
#set place(clearance: 1.2em)

// Layout: a table or figure is one unbreakable block with its caption, so a caption is never
// stranded at a page foot. Tables stay in the text, next to what they support; figures float (see
// fig), so text fills the space a large figure would leave; the floats of a study are placed before
// the next study begins (place.flush). Only a table too long for a page (more than LONG rows) breaks
// across pages, its header repeated.
#let LONG = 40

// tables: no hyphenation in cells, smaller type for wide tables, an optional note underneath
#let tbl-body(t) = {
  set text(size: if t.columns.len() > 7 { 7.5pt } else { 8.5pt }, hyphenate: false)
  set par(justify: false)
  // numbers right-aligned; an item-value table (two columns) reads left to right
  table(columns: t.columns.len(), align: (x, y) => if x == 0 or t.columns.len() == 2 { left } else { right },
    table.header(..t.columns.map(c => strong(c))), ..t.rows.flatten())
}
#let tbl-note(t) = if t.at("note", default: none) != none {
  block(above: 0.5em, width: 100%, align(left, text(8pt, fill: luma(60), t.note)))
}
#let tbl(t) = [
  #show figure: set block(breakable: t.rows.len() > LONG)
  #figure(kind: table, caption: t.title, {
    tbl-body(t)
    tbl-note(t)
  })#label(t.label)
]
// A study's first figure floats to the top or the bottom of a page, whichever is nearer to where it
// is cited; the others to the top only, so that none is pushed below the next study's beginning.
#let fig(f, first) = [#figure(image(f.path, width: f.width * 100%), caption: f.caption,
  placement: if first { auto } else { top })#label(f.label)]
#let paragraphs(s) = for p in s.split("\n\n") { par(p); parbreak() }
#let cite-refs(refs) = if refs.len() > 0 [ (#refs.map(r => ref(label(r))).join(", "))]
#let finding(f) = [#f.text#cite-refs(f.refs).]
#let failure(f) = block(fill: rgb("#fbe9e7"), inset: 6pt, radius: 2pt, width: 100%,
  [#text(weight: "bold", fill: rgb("#b71c1c"))[Failed check.] #f.text#cite-refs(f.refs).])

// ---------------------------------------------------------------- title page
#align(center + horizon)[
  #text(22pt, weight: "bold", data.title)
  #v(1em)
  #text(13pt, data.subtitle)
  #v(2em)
  #text(11pt)[Arm: #data.arm.name]
  #if data.arm.description != "" [ \ #text(10pt, style: "italic", data.arm.description)]
  #v(2em)
  #text(10pt)[Studies: #data.study_titles.join(", ")]
  #v(1em)
  #text(10pt, data.date)
]
#pagebreak()
#outline(depth: 2)
#pagebreak()

// ---------------------------------------------------------------- executive summary
= Executive summary
#for f in data.failures { failure(f) }
#paragraphs(data.executive_intro)
#for f in data.headlines [ - #finding(f) ]

// ---------------------------------------------------------------- the arm
= The arm and its model
#grid(columns: (1fr, 1fr), column-gutter: 1em, align: top, tbl(data.parameters), tbl(data.modal))

The explicit model of De Luca and Siciliano (1991), with assumed clamped-mass modes, reads

$ B(q) dot.double(q) + h(q, dot(q)) + K q + D dot(q) = Q u, $

with $q = (theta_1, theta_2, delta_(1 1), ..., delta_(2 n_2))$ (joint angles in rad, modal
deflections in m), the inertia matrix $B(q)$, the Coriolis and centrifugal forces $h(q, dot(q))$,
$K = "diag"(0, 0, omega_(i j)^2 m_i)$, $D = "diag"(0, 0, 2 zeta_(i j) omega_(i j) m_i)$ and
$Q = mat(I_2; 0)$ mapping the joint torques $u$ (N m) to the joints.
#if data.errata_ref != none [
  The published coefficient list has errors, found against an independent derivation; the corrected
  coefficients, as published and as corrected with their values on this arm, are in #ref(label(data.errata_ref)).
] else [
  #tbl(data.errata)
]
#place.flush()

// ---------------------------------------------------------------- studies
#for s in data.studies [
  #heading(s.title)#label("study:" + s.name)
  #text(9pt, fill: luma(70), s.status_line)

  #if s.failure != none { failure(s.failure) }
  #paragraphs(s.summary)
  #for t in s.tables { tbl(t) }
  #for (k, f) in s.figures.enumerate() { fig(f, k == 0) }
  #place.flush()
]

// ---------------------------------------------------------------- conclusions
= Conclusions
Every statement below is computed from the results of this run and cites the table or figure
that supports it.
#for f in data.failures { failure(f) }
#for s in data.studies [
  #if s.findings.len() > 0 or s.failure != none [
    == #s.title
    #if s.failure != none [ - #finding(s.failure) ]
    #for f in s.findings [ - #finding(f) ]
  ]
]

// ---------------------------------------------------------------- reproducibility
= Reproducibility
#tbl(data.reproducibility)
