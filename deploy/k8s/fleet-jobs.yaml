# A sortie fleet study on Kubernetes: an Indexed Job of @SHARDS@ shards and a merge Job.
# Rendered by deploy/k8s/render.sh (it fills in the @UPPER-CASE@ placeholders); see
# deploy/README.md. Both Jobs mount the claim @PVC@ at /work: the study, its vehicle and
# missions, and the data folder must be there (or in the image); the shards write
# @OUT@.work/shards/K (K = JOB_COMPLETION_INDEX + 1 = 1..@SHARDS@) and the merge writes
# @OUT@. Apply the shards first, wait for them, then the merge:
#   kubectl apply -f jobs.yaml -l sortie.dev/step=shards
#   kubectl wait --for=condition=complete --timeout=24h job/@NAME@-shards
#   kubectl apply -f jobs.yaml -l sortie.dev/step=merge
apiVersion: batch/v1
kind: Job
metadata:
  name: "@NAME@-shards"
  labels:
    app.kubernetes.io/name: "sortie"
    sortie.dev/study: "@NAME@"
    sortie.dev/step: "shards"
spec:
  completionMode: Indexed
  completions: @SHARDS@
  parallelism: @PARALLELISM@
  backoffLimit: @RETRIES@
  template:
    metadata:
      labels:
        app.kubernetes.io/name: "sortie"
        sortie.dev/study: "@NAME@"
        sortie.dev/step: "shards"
    spec:
      restartPolicy: Never
      containers:
        - name: "shard"
          image: "@IMAGE@"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              k=$((JOB_COMPLETION_INDEX + 1)) &&
              exec sortie fleet "$STUDY" --shard "$k/@SHARDS@"
              --out "$OUT.work/shards/$k" --threads "@THREADS@"
          env:
            - name: "STUDY"
              value: "@STUDY@"
            - name: "OUT"
              value: "@OUT@"
            - name: "SORTIE_DATA_DIR"
              value: "@DATA@"
          resources:
            requests:
              cpu: "@THREADS@"
            limits:
              cpu: "@THREADS@"
          volumeMounts:
            - name: "work"
              mountPath: "/work"
      volumes:
        - name: "work"
          persistentVolumeClaim:
            claimName: "@PVC@"
---
apiVersion: batch/v1
kind: Job
metadata:
  name: "@NAME@-merge"
  labels:
    app.kubernetes.io/name: "sortie"
    sortie.dev/study: "@NAME@"
    sortie.dev/step: "merge"
spec:
  completions: 1
  parallelism: 1
  backoffLimit: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: "sortie"
        sortie.dev/study: "@NAME@"
        sortie.dev/step: "merge"
    spec:
      restartPolicy: Never
      containers:
        - name: "merge"
          image: "@IMAGE@"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              missing=""; dirs="";
              for k in $(seq 1 @SHARDS@); do
              if [ -f "$OUT.work/shards/$k/shard.json" ]; then dirs="$dirs $OUT.work/shards/$k";
              else missing="$missing $k"; echo "error: shard $k/@SHARDS@ is missing: $OUT.work/shards/$k has no shard.json" >&2; fi;
              done;
              [ -z "$missing" ] || exit 1;
              exec sortie fleet-merge $dirs --out "$OUT"
          env:
            - name: "OUT"
              value: "@OUT@"
            - name: "SORTIE_DATA_DIR"
              value: "@DATA@"
          resources:
            requests:
              cpu: "1"
          volumeMounts:
            - name: "work"
              mountPath: "/work"
      volumes:
        - name: "work"
          persistentVolumeClaim:
            claimName: "@PVC@"
