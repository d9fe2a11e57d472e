# The physics authority: exactly one per session (it is the clock), so one replica and
# `Recreate` (never two side by side during a rollout). A client of the core router. Images:
# `deploy/docker/build-images.sh --release` (the release profile, not the test one).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: authority
  labels: { app.kubernetes.io/name: authority, app.kubernetes.io/part-of: mate }
spec:
  replicas: 1
  strategy: { type: Recreate }
  selector:
    matchLabels: { app.kubernetes.io/name: authority }
  template:
    metadata:
      labels: { app.kubernetes.io/name: authority, app.kubernetes.io/part-of: mate }
    spec:
      # SIGTERM ends the running episode cleanly (the recorder finalizes its file).
      terminationGracePeriodSeconds: 30
      containers:
        - name: authority
          image: mate-authority:release
          args: ["--session", "compose", "--mode", "client",
                 "--zenoh-config", "/tls/client-authority.json5",
                 "--health-listen", "0.0.0.0:8081"]
          ports:
            - { name: health, containerPort: 8081, protocol: TCP }
          # Ready once its control queryables and liveliness token are declared; alive while
          # its tick loop turns (each tick, or every second between episodes; mate_mesh::health:
          # stale after 30 s).
          readinessProbe:
            httpGet: { path: /readyz, port: health }
            periodSeconds: 5
          livenessProbe:
            httpGet: { path: /livez, port: health }
            periodSeconds: 10
            failureThreshold: 3
          resources:
            # The tick loop needs a whole core to hold 50 Hz with 8 robots. The CPU limit is
            # above the request so that CFS throttling (which stalls a whole quota period,
            # 100 ms by default: five ticks) starts only beyond two cores.
            requests: { cpu: "1", memory: 256Mi }
            limits: { cpu: "2", memory: 1Gi }
          volumeMounts:
            - { name: tls, mountPath: /tls, readOnly: true }
      volumes:
        # Only this identity's key and certificate, the CA certificate and its config: its own
        # secret (deploy/k8s/secrets.sh), read-only, mode 0400.
        - name: tls
          secret:
            secretName: mate-tls-authority
            defaultMode: 256 # 0400
            items:
              - { key: ca.crt, path: ca.crt }
              - { key: authority.crt, path: authority.crt }
              - { key: authority.key, path: authority.key }
              - { key: client-authority.json5, path: client-authority.json5 }
