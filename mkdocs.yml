site_name: jaxdamper
site_description: A differentiable simulator for the design of impact dampers, on JAX
docs_dir: docs
strict: true
validation:             # strict turns each of these warnings into a failure
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Overview: index.md
  - The model and the routes: model.md
  - Gradients and optimisation: gradients.md
  - The cantilever beam: beam.md
  - Forced response: forced.md
  - Performance: performance.md
  - Where the paper and the computation disagree: paper.md
  - What bad input gets: errors.md
  - Inside jaxdamper: internals.md
  - Notebooks:
      - Quick start: notebooks/01_quickstart.ipynb
      - The paper reproduced: notebooks/02_paper_reproduced.ipynb
      - Gradient-based design: notebooks/03_gradient_design.ipynb
      - The beam: notebooks/04_beam.ipynb
      - Speed and accuracy: notebooks/05_speed_accuracy.ipynb
      - Forced response: notebooks/06_forced_response.ipynb
  - API reference: api.md

plugins:
  - search
  - mkdocs-jupyter:
      include: ["*.ipynb"]
      execute: false
      cache: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: google
            extensions:
              - griffe_public_redundant_aliases
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            heading_level: 2
            show_signature_annotations: false
            separate_signature: false
            merge_init_into_class: true
            show_symbol_type_heading: true
            summary: true
            filters: ["!^_"]

markdown_extensions:
  - mdx_breakless_lists   # docstrings start lists without a blank line
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js
