// The flexcontrol report template (Typst). Every variable text comes from data.json,
// written by flexcontrol.report.build; user text is never parsed as markup.
