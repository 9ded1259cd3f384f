//! Figures and HTML/Markdown validation reports from nullstiff analysis results, including the seed paper's figures.
