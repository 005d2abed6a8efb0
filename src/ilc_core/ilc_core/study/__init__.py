"""Monte Carlo studies (Spiegel Sec. 4.4.3, Table 4.2; Sec. 3 convergence sweeps), the ROS-free maths.

``spec``: the study file (plant, laws, trials, model-error bins, seeds, tolerance), checked key by key.
``tasks``: the study as independent, seeded tasks (one law on one truth model); a task's row depends only on it.
``aggregate``: per-task convergence statistics (eq. 4.60's ratios) and the pooled summary per law.
Running the tasks (plants, laws, the distributed engine) lives in sim_plants.study.
"""

from ilc_core.study.aggregate import TaskStatistics, summarise, task_statistics
from ilc_core.study.spec import SpecError, StudySpec, load_spec, parse_spec
from ilc_core.study.tasks import Task, task_list

__all__ = ["SpecError", "StudySpec", "Task", "TaskStatistics", "load_spec", "parse_spec", "summarise",
           "task_list", "task_statistics"]
