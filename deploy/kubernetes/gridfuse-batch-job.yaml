# A gridfuse batch as a Kubernetes Indexed Job: pod I of N maps every N-th job of
# the manifest. Kubernetes sets JOB_COMPLETION_INDEX in each pod; gridfuse takes the
# shard from it, with N from --shard-count (keep it equal to `completions`).
#
#   kubectl apply -f deploy/kubernetes/gridfuse-batch-job.yaml
#   # Wait until the Job ends, Complete or Failed (an index whose batch had failed
#   # jobs exits 2 and fails the Job; its shard still finished and can be merged):
#   until kubectl get job gridfuse-batch \
#       -o jsonpath='{.status.conditions[?(@.status=="True")].type}' \
#       | grep -qE 'Complete|Failed'; do sleep 30; done
#   kubectl run gridfuse-merge --rm -i --restart=Never --image=<same image> \
#     --overrides='<mount the same volume>' -- gridfuse batch-merge /data/out
#
# The manifest, its logs and the output folder live on a volume every pod mounts
# (ReadWriteMany). A pod that is evicted or fails is retried per index
# (backoffLimitPerIndex); the retry skips the jobs that pod had finished. A batch
# whose jobs failed exits with status 2: the pod failure policy then fails that
# index without retrying (the failures are recorded in its shard's summary, and
# retrying would fail the same way). Needs Kubernetes 1.29+ (backoffLimitPerIndex,
# FailIndex).
apiVersion: batch/v1
kind: Job
metadata:
  name: gridfuse-batch
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  podFailurePolicy:
    rules:
      - action: FailIndex
        onExitCodes:
          containerName: gridfuse
          operator: In
          values: [2]
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: gridfuse
          # An image with the gridfuse binary (cargo build --release) and, for a GPU,
          # a Vulkan driver; without an adapter `--backend auto` maps on the CPU.
          image: registry.example.org/gridfuse:latest
          command:
            - gridfuse
            - batch
            - --manifest=/data/runs/manifest.jsonl
            - --out=/data/out
            - --shard-count=8
            - --backend=auto
            - --max-gpu-mb=4096
          resources:
            requests:
              cpu: "4"
              memory: 16Gi
            limits:
              memory: 16Gi
              # nvidia.com/gpu: 1
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: gridfuse-data
