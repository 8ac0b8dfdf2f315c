"""The service's routes, one APIRouter per concern: health, docs, meshes, planning."""
