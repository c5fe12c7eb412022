"""phirl: learn reward functions from robot demonstrations plus progress feedback.

The core library (this package) has no web, SQL or Celery dependency: tasks, demos, labels,
reward nets, algorithms, the training loop and evaluation.
"""

__version__ = "0.1.0"
