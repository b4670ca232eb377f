"""The run report and the experiment comparison: inputs, sections, monitoring checks, Markdown and LaTeX
renderers."""
