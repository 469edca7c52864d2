# One image for every role: docker build -f deploy/Dockerfile -t curiosity-mapper .
FROM python:3.11-slim
WORKDIR /app
# The CPU build of PyTorch first, pinned (an unpinned torch pulls a CUDA build).
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
COPY . /app
RUN pip install --no-cache-dir . && curiosity-mapper worlds list > /dev/null
ENTRYPOINT ["curiosity-mapper"]
