# The recorder and the EAIS worker: one StatefulSet pod, two containers, one episodes volume.
#
# The recorder writes one MCAP file per episode into the volume; the EAIS worker reads every
# closed file (by the path in `recording/{episode}/closed`, so both mount the volume at the same
# path, /recordings) and writes the sampling manifests beside them. The volume is
# ReadWriteOnce: it attaches to one node, so two pods on different nodes could not share it; a
# second container in the recorder's own pod can, which is why the worker lives here and not in
# a Deployment of its own. (A ReadWriteMany class would allow separate pods, at the cost of a
# network filesystem under every MCAP write.)
#
# A StatefulSet, not a Deployment: its volumeClaimTemplate gives the pod a claim of its own that
# outlives it, so a rescheduled recorder finds its earlier files and resumes the episode in the
# next `{episode}.rN.mcap`. One replica: one recorder per session. Images:
# `deploy/docker/build-images.sh --release`; the recorder image's entrypoint is
# `mate recorder --out /recordings`.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: recorder
  labels: { app.kubernetes.io/name: recorder, app.kubernetes.io/part-of: mate }
spec:
  serviceName: recorder
  replicas: 1
  selector:
    matchLabels: { app.kubernetes.io/name: recorder }
  template:
    metadata:
      labels: { app.kubernetes.io/name: recorder, app.kubernetes.io/part-of: mate }
    spec:
      # SIGTERM finalizes the open file (incomplete, with its manifest) before the pod goes.
      terminationGracePeriodSeconds: 60
      containers:
        - name: recorder
          image: mate-recorder:release
          args: ["--session", "compose", "--mode", "client",
                 "--zenoh-config", "/tls/client-recorder.json5",
                 "--health-listen", "0.0.0.0:8081"]
          ports:
            - { name: health, containerPort: 8081, protocol: TCP }
          # Ready once subscribed to the session and a file can be created in /recordings;
          # alive while its writer loop turns (mate_mesh::health: stale after 30 s).
          readinessProbe:
            httpGet: { path: /readyz, port: health }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /livez, port: health }
            periodSeconds: 10
            failureThreshold: 3
          resources:
            # A starting point: ~1,000 messages/s at 8 robots with cameras into zstd chunks;
            # memory for the FIFO of 65,536 samples and the open chunk.
            requests: { cpu: "1", memory: 512Mi }
            limits: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: tls-recorder, mountPath: /tls, readOnly: true }
            - { name: episodes, mountPath: /recordings }
        - name: eais-worker
          image: mate-eais-worker:release
          args: ["--session", "compose", "--mode", "client",
                 "--zenoh-config", "/tls/client-eais-worker.json5",
                 "--health-listen", "0.0.0.0:8082"]
          ports:
            # The pod's containers share one network namespace: a port of its own.
            - { name: health-eais, containerPort: 8082, protocol: TCP }
          readinessProbe:
            httpGet: { path: /readyz, port: health-eais }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /livez, port: health-eais }
            periodSeconds: 10
            failureThreshold: 3
          resources:
            # Bursts as episodes close (the manifest is recomputed over the dataset); idle
            # otherwise.
            requests: { cpu: 250m, memory: 256Mi }
            limits: { cpu: "1", memory: 1Gi }
          volumeMounts:
            - { name: tls-eais-worker, mountPath: /tls, readOnly: true }
            # Read-write: the manifests are written beside the episodes.
            - { name: episodes, mountPath: /recordings }
      volumes:
        # Each container mounts only its own identity's secret (deploy/k8s/secrets.sh):
        # read-only, mode 0400, the four files listed.
        - name: tls-recorder
          secret:
            secretName: mate-tls-recorder
            defaultMode: 256 # 0400
            items:
              - { key: ca.crt, path: ca.crt }
              - { key: recorder.crt, path: recorder.crt }
              - { key: recorder.key, path: recorder.key }
              - { key: client-recorder.json5, path: client-recorder.json5 }
        - name: tls-eais-worker
          secret:
            secretName: mate-tls-eais-worker
            defaultMode: 256 # 0400
            items:
              - { key: ca.crt, path: ca.crt }
              - { key: eais-worker.crt, path: eais-worker.crt }
              - { key: eais-worker.key, path: eais-worker.key }
              - { key: client-eais-worker.json5, path: client-eais-worker.json5 }
  volumeClaimTemplates:
    - metadata:
        name: episodes
        labels: { app.kubernetes.io/part-of: mate }
      spec:
        # One node at a time (see the top of this file); the cluster's default storage class.
        accessModes: [ReadWriteOnce]
        resources:
          # A starting size: camera frames dominate, so size it from a recorded episode of your
          # own (`ls -l` of its .mcap) times the episodes the dataset keeps.
          requests: { storage: 200Gi }
---
# The StatefulSet's governing Service: headless (no virtual IP), it gives the pod its stable
# name `recorder-0.recorder`; nothing connects to it over the mesh (Zenoh goes through the
# router), only to the health ports.
apiVersion: v1
kind: Service
metadata:
  name: recorder
  labels: { app.kubernetes.io/part-of: mate }
spec:
  clusterIP: None
  selector: { app.kubernetes.io/name: recorder }
  ports:
    - { name: health, port: 8081, targetPort: health, protocol: TCP }
    - { name: health-eais, port: 8082, targetPort: health-eais, protocol: TCP }
