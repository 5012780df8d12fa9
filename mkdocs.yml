site_name: stochshape
site_description: Stochastic evolutions of 3-D shapes in function space
docs_dir: docs
site_dir: out/site
strict: true
nav:
  - Home: index.md
  - The model: model.md
  - Running simulations: running.md
  - Loading meshes: meshes.md
  - Parameterisations: parameterisations.md
  - Spherical harmonics: harmonics.md
  - Manifold harmonics: manifold.md
  - Wavelets: wavelets.md
  - Processes: processes.md
  - Fitting: fitting.md
  - Conditioning: conditioning.md
  - Shapes on a tree: trees.md
  - Rendering: rendering.md
  - Reconstruction comparison: compare.md
  - Comparison results: compare_results.md
  - The paper's figures: paper_figures.md
  - Writing a plugin: plugins.md
  - Architecture: architecture.md
  - Benchmarks: benchmarks.md
  - API reference: api.md
theme:
  name: readthedocs
markdown_extensions:
  - tables
  - toc:
      permalink: true
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src, plugins]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
