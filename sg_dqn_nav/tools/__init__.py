"""Drawing and reading what runs leave behind: episode GIFs and PNGs and the scene image the Gymnasium env renders
(``render``), the paper's figures and a bag's trajectory figure (``figures``), training curves, per run and over
seeds (``curves``). Above the methods, below training (which draws its curves) and the ROS wing (which draws its
bags' episodes through here); the wing turns a bag into frames (``sg_dqn_nav.ros.figure``)."""
