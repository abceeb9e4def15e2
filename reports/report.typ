// The flexcontrol report template (Typst). Every variable text comes from data.json,
// written by flexcontrol.report.build; user text is never parsed as markup.
#let data = json("data.json")
#set document(title: data.title)
#set page(paper: "a4", margin: (x: 2cm, y: 2.2cm),
  footer: context [#set text(7.5pt, fill: luma(90)); #data.footer #h(1fr) #counter(page).display("1 / 1", both: true)])
#set text(size: 10pt)
#set par(justify: true)
#set heading(numbering: "1.1")
#show figure.where(kind: table): set block(breakable: true)
#show figure.where(kind: table): set figure.caption(position: top)
#set table(stroke: 0.4pt + luma(150), inset: 4pt)

// tables: no hyphenation in cells, smaller type for wide tables, an optional note underneath
#let tbl(t) = [#figure(kind: table, caption: t.title, {
    set text(size: if t.columns.len() > 7 { 7.5pt } else { 8.5pt }, hyphenate: false)
    set par(justify: false)
    table(columns: t.columns.len(), align: (x, y) => if x == 0 { left } else { right },
      table.header(..t.columns.map(c => strong(c))), ..t.rows.flatten())
  })#label(t.label)
  #if t.at("note", default: none) != none { text(8pt, fill: luma(60), t.note) }]
#let fig(f) = [#figure(image(f.path, width: f.width * 100%), caption: f.caption)#label(f.label)]
#let paragraphs(s) = for p in s.split("\n\n") { par(p); parbreak() }
#let finding(f) = [#f.text (#f.refs.map(r => ref(label(r))).join(", ")).]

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
#paragraphs(data.executive_intro)
#for f in data.headlines [ - #finding(f) ]

// ---------------------------------------------------------------- the arm
= The arm and its model
#tbl(data.parameters)
#tbl(data.modal)

The explicit model of De Luca and Siciliano (1991), with assumed clamped-mass modes, reads

$ B(q) dot.double(q) + h(q, dot(q)) + K q + D dot(q) = Q u, $

with $q = (theta_1, theta_2, delta_(1 1), ..., delta_(2 n_2))$ (joint angles in rad, modal
deflections in m), the inertia matrix $B(q)$, the Coriolis and centrifugal forces $h(q, dot(q))$,
$K = "diag"(0, 0, omega_(i j)^2 m_i)$, $D = "diag"(0, 0, 2 zeta_(i j) omega_(i j) m_i)$ and
$Q = mat(I_2; 0)$ mapping the joint torques $u$ (N m) to the joints.

#tbl(data.errata)

// ---------------------------------------------------------------- studies
#for s in data.studies [
  #pagebreak(weak: true)
  = #s.title
  #text(9pt, fill: luma(70), s.status_line)

  #paragraphs(s.summary)
  #for t in s.tables { tbl(t) }
  #for f in s.figures { fig(f) }
]

// ---------------------------------------------------------------- conclusions
#pagebreak(weak: true)
= Conclusions
Every statement below is computed from the results of this run and cites the table or figure
that supports it.
#for s in data.studies [
  #if s.findings.len() > 0 [
    == #s.title
    #for f in s.findings [ - #finding(f) ]
  ]
]

// ---------------------------------------------------------------- reproducibility
#pagebreak(weak: true)
= Reproducibility
#tbl(data.reproducibility)
