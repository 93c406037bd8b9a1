"""Drawing and reading what runs leave behind: episode GIFs and PNGs (``render``), the paper's figures (``figures``),
training curves over seeds (``curves``). Above the learning code, below the CLI. (Still elsewhere: the Gymnasium
env's ``render_scene``, a training run's own ``plot_training_curves`` and a bag's trajectory figure in the ROS wing.)"""
