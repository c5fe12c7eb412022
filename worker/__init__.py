"""The Celery worker: runs the jobs stored in the database (``runner``) for the broker's messages."""
