# exotune API and worker image: CPU-only torch, the package installed from source.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    EXOTUNE_DATA_DIR=/data
WORKDIR /app

# The CPU build of torch, before the package, so the package's pin finds it installed
# (the default index would pull a multi-GB CUDA build).
RUN pip install torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

COPY pyproject.toml README.md alembic.ini ./
COPY backend ./backend
COPY models ./models
COPY migrations ./migrations
COPY frontend ./frontend
RUN pip install -e . && useradd --create-home --uid 1000 exotune && mkdir -p /data && chown exotune /data

USER exotune
VOLUME ["/data"]
EXPOSE 8000
CMD ["exotune", "serve", "--host", "0.0.0.0", "--port", "8000"]
