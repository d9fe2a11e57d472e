# The core Zenoh router (mutual TLS + access control), reachable in the cluster as
# `router-core:7447` (the name its certificate carries) and from remote sites through the
# LoadBalancer. Its config, key and certificate come from its own secret, `mate-tls-router-core`:
#   deploy/tls/gen-certs.sh && mate acl --assignment deploy/config/assignment.toml --out deploy/tls/out
#   deploy/k8s/secrets.sh deploy/tls/out
apiVersion: apps/v1
kind: Deployment
metadata:
  name: router-core
  labels: { app.kubernetes.io/name: router-core, app.kubernetes.io/part-of: mate }
spec:
  replicas: 1
  selector:
    matchLabels: { app.kubernetes.io/name: router-core }
  template:
    metadata:
      labels: { app.kubernetes.io/name: router-core, app.kubernetes.io/part-of: mate }
    spec:
      containers:
        - name: router
          image: mate-router:release
          args: ["--zenoh-config", "/tls/router-core.json5"]
          ports:
            - { name: zenoh-tls, containerPort: 7447, protocol: TCP }
          # `mate router` is a Zenoh session in router mode, with no REST or admin plugin
          # enabled (and no health endpoint of a MATE service): the probes check that its TLS
          # listener accepts connections.
          readinessProbe:
            tcpSocket: { port: zenoh-tls }
            periodSeconds: 5
          livenessProbe:
            tcpSocket: { port: zenoh-tls }
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests: { cpu: 250m, memory: 128Mi }
            limits: { cpu: "1", memory: 512Mi }
          volumeMounts:
            - { name: tls, mountPath: /tls, readOnly: true }
      volumes:
        # Only this identity's key and certificate, the CA certificate and its config: its own
        # secret (deploy/k8s/secrets.sh), read-only, mode 0400.
        - name: tls
          secret:
            secretName: mate-tls-router-core
            defaultMode: 256 # 0400
            items:
              - { key: ca.crt, path: ca.crt }
              - { key: router-core.crt, path: router-core.crt }
              - { key: router-core.key, path: router-core.key }
              - { key: router-core.json5, path: router-core.json5 }
---
apiVersion: v1
kind: Service
metadata:
  name: router-core
  labels: { app.kubernetes.io/part-of: mate }
spec:
  selector: { app.kubernetes.io/name: router-core }
  ports:
    - { name: zenoh-tls, port: 7447, targetPort: zenoh-tls, protocol: TCP }
---
# Remote sites' edge routers dial in here (TLS; the ACL admits only the configured names).
apiVersion: v1
kind: Service
metadata:
  name: router-core-public
  labels: { app.kubernetes.io/part-of: mate }
spec:
  type: LoadBalancer
  selector: { app.kubernetes.io/name: router-core }
  ports:
    - { name: zenoh-tls, port: 7447, targetPort: zenoh-tls, protocol: TCP }
