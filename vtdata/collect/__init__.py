"""The simulator -> datasets: scripted recording (:mod:`~vtdata.collect.record`), teleoperation
sessions (:mod:`~vtdata.collect.session`, :mod:`~vtdata.collect.viewer`) and raw logs written while
recording (:mod:`~vtdata.collect.rawlog`)."""
