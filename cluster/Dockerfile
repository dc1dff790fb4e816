# The image every node of the cluster files runs (cluster/ray-cluster.yaml, cluster/rayjob.yaml):
# Ray of the pinned version, the project's dependencies, the project itself at /home/ray/dextog_dist.
#   docker build -f cluster/Dockerfile -t REGISTRY/dextog-dist:0.1.0 . && docker push REGISTRY/dextog-dist:0.1.0
# then put that name in both cluster files. The Ray version of the base image is the pin of
# cluster/requirements.txt: nodes and drivers of different Ray versions refuse to talk.
FROM rayproject/ray:2.61.0-py311-gpu
# torch from the CUDA index matching the nodes' driver: PyPI's default wheel may not match it.
ARG TORCH_INDEX=https://download.pytorch.org/whl/cu128
COPY --chown=ray:users cluster/requirements.txt /tmp/requirements.txt
RUN pip install --no-cache-dir torch==2.13.0 --index-url "$TORCH_INDEX" \
    && pip install --no-cache-dir -r /tmp/requirements.txt
WORKDIR /home/ray/dextog_dist
COPY --chown=ray:users . /home/ray/dextog_dist
# --no-deps: every dependency is pinned above; pip must not re-resolve torch to a CUDA build of its own.
RUN pip install --no-cache-dir --no-deps -e .
