# The gensss book. Build it with `make book` (python book/build.py): that executes the
# chapters with caching and renders with Quarto where the `quarto` command exists, with
# nbconvert otherwise. Plain `quarto render` works too and executes every chapter itself
# (set GENSSS_SCALE=smoke|standard|paper first; the default is standard).
project:
  type: book
  output-dir: _book
  # Notebooks run with their own folder (book/) as the working directory, as book/build.py
  # does.
  execute-dir: file

book:
  title: "GenSSS, reproduced"
  subtitle: "A genetic algorithm for measured subsurface scattering representation, rebuilt on synthetic materials"
  chapters:
    - index.qmd          # Quarto wants the index beside this file; it includes book/index.md
    - book/01-method.ipynb
    - book/02-materials.ipynb
    - book/03-reparameterization.ipynb
    - book/04-transformation-search.ipynb
    - book/05-table2.ipynb
    - book/06-baselines.ipynb
    - book/07-k-sweep.ipynb
    - book/08-responses.ipynb
    - book/09-storage.ipynb
    - book/10-homogeneous.ipynb
    - book/11-cost.ipynb
    - book/12-rendering.ipynb
    - book/13-render-times.ipynb
    - book/14-renders.ipynb
    - book/15-when-gensss-wins.ipynb
    - book/90-claims.ipynb

bibliography: book/references.bib

execute:
  enabled: true

format:
  html:
    theme: cosmo
    code-fold: true
    fig-format: png
    embed-resources: false
