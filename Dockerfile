# rownav appliance image (Raspberry Pi 5: build for linux/arm64). Serial devices are passed in with
# --device; the database lives on a volume so runs and the persisted segment index survive.
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
RUN apt-get update \
 && apt-get install -y --no-install-recommends libproj25 proj-data \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/rownav
COPY pyproject.toml README.md ./
COPY app ./app
COPY nav ./nav
COPY drivers ./drivers
COPY migrations ./migrations
COPY web ./web
# Editable install: the page (web/) and the migrations are found next to the code.
RUN pip install --no-cache-dir -e .

VOLUME ["/var/lib/rownav"]
EXPOSE 8000 8080
# Hardware by default; pass --sim to run on the simulator. ROWNAV_TOKEN sets the operator token.
ENTRYPOINT ["rownav", "serve", "--host", "0.0.0.0", "--db", "/var/lib/rownav/rownav.db"]
CMD ["--config", "/etc/rownav/config.yaml"]
