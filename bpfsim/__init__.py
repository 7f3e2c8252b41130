"""bpfsim: the synthetic multi-camera harness for the bpf tracker.

MoCap clips (:mod:`bpfsim.mocap`) -> subject cone body and configurations
(:mod:`bpfsim.bodyfit`) -> scenes (:mod:`bpfsim.scene`) -> rendering
(:mod:`bpfsim.render`) -> evidence (:mod:`bpfsim.evidence`) -> sequence files
(:mod:`bpfsim.seqio`) -> tracking (:mod:`bpfsim.tracking`, using
:mod:`tracker`) -> run logs (:mod:`bpfsim.runlog`).
"""

__version__ = "0.1.0"
