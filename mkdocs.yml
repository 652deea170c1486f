site_name: hrljax
site_description: Hierarchical reinforcement learning on MuJoCo robot physics, end to end under jax.jit on a CPU
docs_dir: docs
site_dir: .cache/site
theme:
  name: material
  features: [navigation.sections, content.code.copy]
markdown_extensions: [tables, admonition, toc]
nav:
  - Home: index.md
  - Architecture: architecture.md
  - Extending: extending.md
  - Command line: cli.md
  - Runs and checkpoints: runs.md
  - Physics backends: backends.md
  - Performance: performance.md
  - Studies:
      - Orchard harvesting: studies/orchard.md
      - HRL under attack: studies/hrl.md
      - Panda reach and avoid: studies/panda.md
      - Navigation and planners: studies/navigation.md
      - MountainCar: studies/mountain_car.md
      - DDPG against PID: studies/control.md
