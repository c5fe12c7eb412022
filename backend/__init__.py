"""The phirl annotation and training service: FastAPI over SQLAlchemy (see backend/README.md)."""
