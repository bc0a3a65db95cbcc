# Conda users: conda env create -f environment.yml && conda activate gensss && pip install -e . --no-deps
# The same requirements as pyproject.toml (tests/test_environment.py keeps the two in step).
# torch comes first and pinned to a CPU-friendly release; see the README for CUDA.
name: gensss
channels:
  - conda-forge
dependencies:
  - python=3.11
  - pip
  - pip:
      - torch==2.13.0
      - numpy>=1.26
      - scipy>=1.11
      - tqdm>=4.66
      - threadpoolctl>=3.1
      - matplotlib>=3.8
      - colour-science>=0.4.4
      - tensorly>=0.8
      - scikit-learn>=1.4
      - cma>=3.3
      - mitsuba==3.9.1
      - pyvista>=0.43
      - nbclient>=0.10
      - nbconvert>=7.16
      - nbformat>=5.10
      - ipykernel>=6.29
      - pyyaml>=6
      - pybtex>=0.24
      - nbstripout>=0.7
      - django-static-mathjax>=3.2
      - playwright>=1.40
      - jupyterlab>=4
      - ipywidgets>=8
      - pytest>=8
      - pytest-xdist>=3.5
      - ruff>=0.5
      - hypothesis>=6.100
      - jupyter_server>=2
